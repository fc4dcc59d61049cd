//! The lane ABA against its twin, the scalar ABA of each lane's model: four differently
//! perturbed UR10s (the unrolled chain) and four with dense frames (the joint loops), on
//! random states across and beyond the joint range, bit for bit (a NaN as any NaN).

use rbfst_controller::aba::{joint_sin_cos, AbaModel, AbaWorkspace};
use rbfst_controller::{JointVec, Model, Vec3, NJ};
use rbfst_kernels::lanes::{aba_sin_cos_x4, aba_sin_cos_x4_portable, gather_joints, gather_sin_cos, lane, lanes_model, F64x4};
use rbfst_kernels::portable;

/// Uniform in [-1, 1) from a xorshift64 state.
fn uniform(x: &mut u64) -> f64 {
    *x ^= *x << 13;
    *x ^= *x >> 7;
    *x ^= *x << 17;
    2.0 * ((*x >> 11) as f64 / (1u64 << 53) as f64) - 1.0
}

/// The UR10 with each link's mass, centre of mass and inertia moved by up to 20 %, 2 cm and
/// 20 % (SPEC §1's kind of perturbation, drawn from `seed`).
fn perturbed(base: &Model<f64>, seed: u64) -> Model<f64> {
    let mut x = seed;
    let mut m = *base;
    for j in m.joints.iter_mut() {
        j.mass *= 1.0 + 0.2 * uniform(&mut x);
        j.com += Vec3::new(uniform(&mut x), uniform(&mut x), uniform(&mut x)) * 0.02;
        j.inertia *= 1.0 + 0.2 * uniform(&mut x);
    }
    m
}

fn canon(x: f64) -> u64 {
    if x.is_nan() {
        u64::MAX
    } else {
        x.to_bits()
    }
}

#[test]
fn lane_aba_equals_the_scalar_aba_of_each_lane_to_the_bit() {
    for base in [Model::<f64>::ur10(), Model::<f64>::ur10().with_dense_frames()] {
        let scalar: [AbaModel<f64>; 4] = core::array::from_fn(|l| AbaModel::new(&perturbed(&base, 17 + l as u64)));
        let lanes = lanes_model([&scalar[0], &scalar[1], &scalar[2], &scalar[3]]).expect("one chain in four lanes");
        let (mut wl, mut ws) = (AbaWorkspace::<F64x4>::new(), AbaWorkspace::<f64>::new());
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for k in 0..4000 {
            let mut state = |scale: f64| -> [JointVec<f64>; 4] { core::array::from_fn(|_| JointVec::from_fn(|_, _| scale * uniform(&mut x))) };
            let mut q = state(7.0);
            let qd = state(4.0);
            let tau = state(150.0);
            if k % 97 == 0 {
                q[k % 4][k % NJ] = [f64::NAN, f64::INFINITY, 1e6, -0.0][k / 97 % 4];
            }
            let sc: [[(f64, f64); NJ]; 4] = q.map(|q| joint_sin_cos(&q));
            let sc_lanes = gather_sin_cos(&sc);
            let (qdl, taul) = (gather_joints([&qd[0], &qd[1], &qd[2], &qd[3]]), gather_joints([&tau[0], &tau[1], &tau[2], &tau[3]]));
            // The dispatched kernel (AVX2 where the CPU has it) and the portable build.
            let got = [aba_sin_cos_x4(&lanes, &mut wl, &sc_lanes, &qdl, &taul), aba_sin_cos_x4_portable(&lanes, &mut wl, &sc_lanes, &qdl, &taul)];
            for l in 0..4 {
                let want = portable::aba_sin_cos(&scalar[l], &mut ws, &sc[l], &qd[l], &tau[l]);
                for g in &got {
                    assert_eq!(lane(g, l).map(canon), want.map(canon), "state {k}, lane {l}: {} vs {want}", lane(g, l));
                }
            }
        }
    }
}

#[test]
fn lanes_refuse_models_that_are_not_one_chain() {
    let (a, b) = (AbaModel::new(&Model::<f64>::ur10()), AbaModel::new(&Model::<f64>::ur10().with_dense_frames()));
    assert!(lanes_model([&a, &a, &a, &a]).is_some());
    assert!(lanes_model([&a, &a, &b, &a]).is_none(), "joint kinds differ");
    let mut c = a;
    let t = &mut c.joints[2].trans;
    let k = (0..3).find(|&k| t[k] != 0.0).expect("joint 3 is offset from joint 2");
    t[k] = 0.0;
    assert!(lanes_model([&a, &c, &a, &a]).is_none(), "a translation's zeros differ");
}

#[test]
fn lane_arithmetic_is_f64_arithmetic_in_each_lane() {
    let mut x = 7u64;
    for _ in 0..10_000 {
        let (a, b): ([f64; 4], [f64; 4]) = (core::array::from_fn(|_| 1e3 * uniform(&mut x)), core::array::from_fn(|_| uniform(&mut x)));
        let (va, vb) = (F64x4::new(a), F64x4::new(b));
        for l in 0..4 {
            assert_eq!((va + vb).to_array()[l].to_bits(), (a[l] + b[l]).to_bits());
            assert_eq!((va - vb).to_array()[l].to_bits(), (a[l] - b[l]).to_bits());
            assert_eq!((va * vb).to_array()[l].to_bits(), (a[l] * b[l]).to_bits());
            assert_eq!((va / vb).to_array()[l].to_bits(), (a[l] / b[l]).to_bits());
            assert_eq!((-va).to_array()[l].to_bits(), (-a[l]).to_bits());
        }
    }
    assert_eq!((-F64x4::splat(0.0)).to_array(), [-0.0; 4]);
}
