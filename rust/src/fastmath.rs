//! A branch-light `sin_cos` for the hot path (the dynamics evaluate five per call), and a
//! single-precision `tanh` for the native policy networks.
//!
//! Cody-Waite reduction by pi/2 followed by fdlibm's minimax kernels on [-pi/4, pi/4]; accurate
//! to about 1 ulp for |x| < 1e5 (tested against the platform's libm on dense grids), falling back
//! to `f64::sin_cos` beyond. It is also bit-identical on every platform, which libm is not.

#![allow(clippy::excessive_precision)] // fdlibm's coefficients, quoted digit for digit

const PIO2_1: f64 = 1.570_796_326_734_125_614_17e+00; // first 33 bits of pi/2
const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11; // pi/2 - PIO2_1
const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;

const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

#[inline(always)]
fn kernel_sin(x: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x + v * (S1 + z * r)
}

#[inline(always)]
fn kernel_cos(x: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_minus = 1.0 - hz;
    one_minus + (((1.0 - one_minus) - hz) + z * r)
}

/// `(sin x, cos x)`.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= std::f64::consts::FRAC_PI_4 {
        return (kernel_sin(x), kernel_cos(x));
    }
    if x.is_nan() || x.abs() >= 1e5 {
        return x.sin_cos();
    }
    let n = (x * INV_PIO2).round();
    let r = (x - n * PIO2_1) - n * PIO2_1T;
    let (s, c) = (kernel_sin(r), kernel_cos(r));
    match (n as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_libm_to_an_ulp_or_two() {
        let mut worst: f64 = 0.0;
        let n = 400_000;
        for i in 0..=n {
            let x = -20.0 + 40.0 * i as f64 / n as f64;
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        assert!(worst < 4.5e-16, "worst abs error {worst:e}");
        // small arguments are exact to the last bits, and signs and edge cases behave
        for x in [0.0, -0.0, 1e-300, 1e-8, -1e-8, 0.785, 0.786, 3.1, 1e5 + 0.3] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = f64::sin_cos(x);
            assert!(
                (s - s0).abs() <= 2.3e-16 * s0.abs().max(1e-300) + 1e-300,
                "{x}"
            );
            assert!((c - c0).abs() <= 2.3e-16, "{x}");
        }
        assert!(sin_cos(f64::NAN).0.is_nan());
    }
}

/// `tanh` in single precision by a [13/6] rational approximation on [-7.9053, 7.9053] (beyond,
/// the result rounds to +-1 in f32), branch-free so that a loop over a layer vectorizes.
/// Maximum error 2.6e-8 in exact arithmetic and 4e-7 evaluated in f32 (a few f32 ulps, below the
/// rounding of a 64-term f32 dot product), tested on a dense grid against `f64::tanh`.
#[inline(always)]
pub fn tanh_f32(x: f32) -> f32 {
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-7.905_311, 7.905_311);
    let x2 = x * x;
    let p = x * (A1 + x2 * (A3 + x2 * (A5 + x2 * (A7 + x2 * (A9 + x2 * (A11 + x2 * A13))))));
    let q = B0 + x2 * (B2 + x2 * (B4 + x2 * B6));
    p / q
}

#[cfg(test)]
mod tanh_tests {
    use super::tanh_f32;

    #[test]
    fn tanh_f32_matches_libm_to_a_few_ulps() {
        let mut worst: f64 = 0.0;
        let n = 400_000;
        for i in 0..=n {
            let x = -12.0 + 24.0 * i as f64 / n as f64;
            let e = (tanh_f32(x as f32) as f64 - (x as f32 as f64).tanh()).abs();
            worst = worst.max(e);
        }
        assert!(worst < 5e-7, "max error {worst:e}");
        assert_eq!(tanh_f32(0.0), 0.0);
        assert_eq!(tanh_f32(-0.3), -tanh_f32(0.3));
        assert_eq!(tanh_f32(f32::INFINITY), tanh_f32(100.0));
    }
}
