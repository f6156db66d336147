//! Test support: an independent quadrature rule.
#![allow(dead_code, clippy::panic)]

/// Composite Gauss-Kronrod (7-15) quadrature, independent of the crate's Gauss-Legendre rule.
pub fn quad(f: &dyn Fn(f64) -> f64, a: f64, b: f64, tol: f64) -> f64 {
    const XGK: [f64; 8] = [
        0.991_455_371_120_812_6,
        0.949_107_912_342_758_5,
        0.864_864_423_359_769_1,
        0.741_531_185_599_394_4,
        0.586_087_235_467_691_1,
        0.405_845_151_377_397_2,
        0.207_784_955_007_898_5,
        0.0,
    ];
    const WGK: [f64; 8] = [
        0.022_935_322_010_529_22,
        0.063_092_092_629_978_55,
        0.104_790_010_322_250_18,
        0.140_653_259_715_525_92,
        0.169_004_726_639_267_9,
        0.190_350_578_064_785_4,
        0.204_432_940_075_298_9,
        0.209_482_141_084_727_83,
    ];
    const WG: [f64; 4] =
        [0.129_484_966_168_869_7, 0.279_705_391_489_276_7, 0.381_830_050_505_118_9, 0.417_959_183_673_469_4];
    fn gk(f: &dyn Fn(f64) -> f64, a: f64, b: f64) -> (f64, f64) {
        let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
        let f0 = f(c);
        let (mut k, mut g) = (WGK[7] * f0, WG[3] * f0);
        for i in 0..7 {
            let s = f(c - h * XGK[i]) + f(c + h * XGK[i]);
            k += WGK[i] * s;
            if i % 2 == 1 {
                g += WG[i / 2] * s;
            }
        }
        (k * h, ((k - g) * h).abs())
    }
    // The integrands are smooth, so a fixed composite rule converges fast; the requested
    // tolerance picks the panel count and is checked against a rule with twice the panels.
    let composite = |panels: usize| -> (f64, f64) {
        let h = (b - a) / panels as f64;
        (0..panels)
            .map(|i| gk(f, a + i as f64 * h, a + (i + 1) as f64 * h))
            .fold((0.0, 0.0), |s, v| (s.0 + v.0, s.1 + v.1))
    };
    let panels = if tol < 1e-12 { 256 } else { 48 };
    let (coarse, _) = composite(panels);
    let (fine, err) = composite(2 * panels);
    // The reference must be far more accurate than the 1e-8 the tests ask of the closed forms:
    // require agreement of the two panel counts to 1e-10 relative (or the requested tolerance).
    assert!(
        (fine - coarse).abs() <= 1e-10 * fine.abs().max(1e-6) + 1e3 * tol + err,
        "quadrature not converged: {coarse} vs {fine}"
    );
    fine
}
