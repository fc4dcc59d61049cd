//! The loader's errors: one enum per operation (parse, chain, calibration, registry), each
//! message naming the file, joint, link or field at fault and what was expected. Each message
//! holds its cause's text (no `source()` chain, so `{:#}` does not repeat it).

/// Reading a URDF file's XML into [`crate::Urdf`].
#[derive(Debug, thiserror::Error)]
pub enum ParseError {
    /// Not well-formed XML.
    #[error("not well-formed XML: {0}")]
    Xml(roxmltree::Error),
    /// The root element is not `<robot>`.
    #[error("the root element is <{0}>, expected <robot>")]
    NotARobot(String),
    /// A field is missing or not what the URDF format allows.
    #[error("{element}: {problem}")]
    Field {
        /// The element, e.g. `joint 'elbow_joint' <limit>`.
        element: String,
        /// What is wrong, with the value found and the accepted range.
        problem: String,
    },
}

/// Extracting the serial chain from a parsed URDF.
#[derive(Debug, thiserror::Error)]
pub enum ChainError {
    /// A joint the core cannot model (prismatic, floating, planar, a branch, a bad limit or axis).
    #[error("joint '{joint}': {problem}")]
    Joint {
        /// URDF joint name.
        joint: String,
        /// What is wrong.
        problem: String,
    },
    /// A link that is not a rigid body or breaks the tree.
    #[error("link '{link}': {problem}")]
    Link {
        /// URDF link name.
        link: String,
        /// What is wrong.
        problem: String,
    },
    /// The tree as a whole (no root, several roots, not six moving joints).
    #[error("{0}")]
    Tree(String),
}

/// Reading a `default_kinematics.yaml` calibration or applying it to a chain.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    /// Not YAML.
    #[error("not YAML: {0}")]
    Yaml(yaml_rust2::ScanError),
    /// A field is missing, unknown or not a finite number.
    #[error("{field}: {problem}")]
    Field {
        /// The field, e.g. `kinematics.forearm.x`.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The calibration does not describe this URDF's frames.
    #[error("joint '{joint}' ({key}): {problem}")]
    Mismatch {
        /// URDF joint name.
        joint: String,
        /// Calibration key (`shoulder`, `upper_arm`, ...).
        key: &'static str,
        /// How far the calibration is from the URDF and the accepted bound.
        problem: String,
    },
    /// The calibrated chain fails the chain's checks.
    #[error("the calibrated chain: {0}")]
    Chain(ChainError),
}

/// Choosing and loading a robot ([`crate::Robot`]).
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// `--robot NAME` with a name the registry does not hold.
    #[error("robot '{0}' is not known: accepted names are {names}", names = crate::ROBOT_NAMES.join(", "))]
    UnknownName(String),
    /// Both `--robot` and `--urdf`.
    #[error("--robot {0} and --urdf {1} both choose the arm: give one")]
    Both(String, String),
    /// A file could not be read.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        error: std::io::Error,
    },
    /// The URDF could not be parsed.
    #[error("{path}: {error}")]
    Parse {
        /// The file (or registry name).
        path: String,
        /// Why.
        error: ParseError,
    },
    /// The URDF's chain is not a 6-joint serial arm the core can model.
    #[error("{path}: {error}")]
    Chain {
        /// The file (or registry name).
        path: String,
        /// Why.
        error: ChainError,
    },
    /// The calibration file could not be read or applied.
    #[error("{path}: {error}")]
    Calibration {
        /// The calibration file.
        path: String,
        /// Why.
        error: CalibrationError,
    },
}

// Conversions written out (not `#[from]`, which would also make the cause a `source()`).
impl From<roxmltree::Error> for ParseError {
    fn from(e: roxmltree::Error) -> Self {
        ParseError::Xml(e)
    }
}

impl From<yaml_rust2::ScanError> for CalibrationError {
    fn from(e: yaml_rust2::ScanError) -> Self {
        CalibrationError::Yaml(e)
    }
}

impl From<ChainError> for CalibrationError {
    fn from(e: ChainError) -> Self {
        CalibrationError::Chain(e)
    }
}
