//! Where a session's output values come from: any [`ValueSource`], or the [`VariableStore`].

use super::*;

/// Where output values come from. `None` sends the type's zero.
pub trait ValueSource {
    /// Current value of `name`, which the recipe declares as `ty`.
    fn value(&self, name: &str, ty: RtdeType) -> Option<Value>;
}

impl<F: Fn(&str, RtdeType) -> Option<Value>> ValueSource for F {
    fn value(&self, name: &str, ty: RtdeType) -> Option<Value> {
        self(name, ty)
    }
}

/// A name → value map, the simplest [`ValueSource`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VariableStore {
    pub(super) values: HashMap<String, Value>,
}

impl VariableStore {
    /// Empty: every variable reads as zero.
    pub fn new() -> VariableStore {
        VariableStore::default()
    }

    /// A powered-on idle robot: `robot_mode` 7 (RUNNING), `safety_mode` and
    /// `safety_status` 1 (NORMAL), `runtime_state` 1 (STOPPED),
    /// `speed_scaling` and `target_speed_fraction` 1, `robot_status_bits` 1
    /// (power on), `safety_status_bits` 1 (normal mode), 48 V supplies.
    pub fn idle_robot() -> VariableStore {
        let mut s = VariableStore::new();
        s.set("robot_mode", Value::Int32(7));
        s.set("safety_mode", Value::Int32(1));
        s.set("safety_status", Value::Int32(1));
        s.set("runtime_state", Value::UInt32(1));
        s.set("speed_scaling", Value::Double(1.0));
        s.set("target_speed_fraction", Value::Double(1.0));
        s.set("robot_status_bits", Value::UInt32(1));
        s.set("safety_status_bits", Value::UInt32(1));
        s.set("actual_main_voltage", Value::Double(48.0));
        s.set("actual_robot_voltage", Value::Double(48.0));
        s
    }

    /// Sets a value.
    pub fn set(&mut self, name: &str, value: Value) {
        match self.values.get_mut(name) {
            Some(v) => *v = value,
            None => {
                self.values.insert(name.to_owned(), value);
            }
        }
    }

    /// Reads a value.
    pub fn get(&self, name: &str) -> Option<Value> {
        self.values.get(name).copied()
    }
}

impl ValueSource for VariableStore {
    fn value(&self, name: &str, _ty: RtdeType) -> Option<Value> {
        self.get(name)
    }
}
