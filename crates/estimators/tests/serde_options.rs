//! The settings types read from and write to a settings file (feature `serde`).
#![cfg(feature = "serde")]
#![allow(clippy::unwrap_used)]

use estimators::{ParticleFilterOptions, Regularisation, ResamplePolicy, Resampling};

#[test]
fn options_round_trip_and_default_missing_keys() {
    let options = ParticleFilterOptions {
        resampling: Resampling::Residual,
        policy: ResamplePolicy::EssBelow(0.5),
        regularisation: Regularisation::GaussianKernel { bandwidth_factor: 0.8 },
    };
    let text = serde_json::to_string(&options).unwrap();
    assert_eq!(
        text,
        r#"{"resampling":"residual","policy":{"ess_below":0.5},"regularisation":{"gaussian_kernel":{"bandwidth_factor":0.8}}}"#
    );
    assert_eq!(serde_json::from_str::<ParticleFilterOptions>(&text).unwrap(), options);
    // Every key is optional; a missing one takes its default (regularisation off).
    let partial: ParticleFilterOptions = serde_json::from_str(r#"{"policy":"never"}"#).unwrap();
    assert_eq!(partial, ParticleFilterOptions { policy: ResamplePolicy::Never, ..Default::default() });
    let on: ParticleFilterOptions =
        serde_json::from_str(r#"{"regularisation":{"gaussian_kernel":{"bandwidth_factor":1.0}}}"#).unwrap();
    assert_eq!(on.regularisation, Regularisation::gaussian());
    // Typos are errors, not silently ignored settings.
    assert!(serde_json::from_str::<ParticleFilterOptions>(r#"{"regularization":"off"}"#).is_err());
    assert!(
        serde_json::from_str::<ParticleFilterOptions>(
            r#"{"regularisation":{"gaussian_kernel":{"bandwidth":1}}}"#
        )
        .is_err()
    );
    // Deserialising does not validate; the filter does.
    let bad: ParticleFilterOptions =
        serde_json::from_str(r#"{"regularisation":{"gaussian_kernel":{"bandwidth_factor":-1.0}}}"#).unwrap();
    assert!(bad.validate().is_err());
}
