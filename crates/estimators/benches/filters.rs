//! Particle filter and EKF steps on the paper's walking-robot setting: state (x, y, phi) in
//! mm / rad, input (step length, turn), additive noise diag(3.5 mm, 3.5 mm, 1 deg)^2, range
//! measurements to 4 landmarks with 5 mm noise.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use estimators::nalgebra::DVector;
use estimators::{
    AdditiveNoise, DeterministicTransition, ExtendedKalmanFilter, GaussianSampler, Matrix, MeasurementModel,
    MeasurementNoise, ParticleFilter, ParticleFilterOptions, Resampling, TransitionModel, Vector,
};
use rand::SeedableRng;
use rand_distr::Distribution;
use rand_xoshiro::Xoshiro256PlusPlus;

struct Walker;
impl DeterministicTransition<3> for Walker {
    type Input = (f64, f64);
    fn apply(&self, x: &Vector<3>, u: &(f64, f64)) -> Vector<3> {
        let phi = x[2] + u.1;
        Vector::<3>::new(x[0] + u.0 * phi.cos(), x[1] + u.0 * phi.sin(), phi)
    }
    fn jacobian(&self, x: &Vector<3>, u: &(f64, f64)) -> Matrix<3> {
        let phi = x[2] + u.1;
        Matrix::<3>::new(1.0, 0.0, -u.0 * phi.sin(), 0.0, 1.0, u.0 * phi.cos(), 0.0, 0.0, 1.0)
    }
}

struct RangeSensor {
    landmarks: Vec<Vector<2>>,
    std: f64,
}
impl MeasurementModel<3> for RangeSensor {
    fn measurement_dim(&self) -> usize {
        self.landmarks.len()
    }
    fn measure_into(&self, x: &Vector<3>, out: &mut DVector<f64>) {
        for (o, l) in out.iter_mut().zip(&self.landmarks) {
            *o = ((x[0] - l[0]).powi(2) + (x[1] - l[1]).powi(2)).sqrt();
        }
    }
    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Diagonal(DVector::from_element(self.landmarks.len(), self.std))
    }
}

fn setup() -> (AdditiveNoise<Walker, 3>, RangeSensor, Vector<3>, Matrix<3>) {
    let q = Matrix::<3>::from_diagonal(&Vector::<3>::new(
        3.5f64.powi(2),
        3.5f64.powi(2),
        1f64.to_radians().powi(2),
    ));
    let model = AdditiveNoise::new(Walker, q).unwrap();
    let landmarks = vec![
        Vector::<2>::new(-500.0, -500.0),
        Vector::<2>::new(500.0, -500.0),
        Vector::<2>::new(-500.0, 500.0),
        Vector::<2>::new(500.0, 500.0),
    ];
    let sensor = RangeSensor { landmarks, std: 5.0 };
    let x0 = Vector::<3>::new(0.0, -140.0, 0.0);
    let p0 = Matrix::<3>::from_diagonal(&Vector::<3>::new(100.0, 100.0, 0.01));
    (model, sensor, x0, p0)
}

/// The truth walks a circle (constant turn) so it stays among the landmarks forever; each
/// benchmark iteration advances it by one step and measures (a few hundred ns of the total).
struct Truth {
    x: Vector<3>,
    noise: GaussianSampler<3>,
    measurement_noise: f64,
    rng: Xoshiro256PlusPlus,
    z: DVector<f64>,
}
impl Truth {
    fn step(&mut self, model: &AdditiveNoise<Walker, 3>, sensor: &RangeSensor, u: &(f64, f64)) {
        let w = self.noise.sample(&mut self.rng);
        self.x = model.transition(&self.x, u, &w);
        sensor.measure_into(&self.x, &mut self.z);
        for z in self.z.iter_mut() {
            let v: f64 = rand_distr::StandardNormal.sample(&mut self.rng);
            *z += self.measurement_noise * v;
        }
    }
}

fn truth(model: &AdditiveNoise<Walker, 3>, x0: Vector<3>) -> Truth {
    Truth {
        x: x0,
        noise: GaussianSampler::process_noise(model).unwrap(),
        measurement_noise: 5.0,
        rng: Xoshiro256PlusPlus::seed_from_u64(1),
        z: DVector::zeros(4),
    }
}

fn particle_filter(c: &mut Criterion) {
    let (model, sensor, x0, p0) = setup();
    let u = (60.0, 25f64.to_radians());
    let mut group = c.benchmark_group("particle_filter");
    for (name, resampling) in [
        ("step_500_particles_4_ranges_systematic", Resampling::Systematic),
        ("step_500_particles_4_ranges_stratified", Resampling::Stratified),
        ("step_500_particles_4_ranges_multinomial", Resampling::Multinomial),
        ("step_500_particles_4_ranges_residual", Resampling::Residual),
    ] {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        let options = ParticleFilterOptions { resampling, ..Default::default() };
        let mut pf = ParticleFilter::from_gaussian(x0, p0, 500, options, &mut rng).unwrap();
        let mut world = truth(&model, x0);
        group.bench_function(name, |b| {
            b.iter(|| {
                world.step(&model, &sensor, &u);
                pf.predict(&model, &u, &mut rng).unwrap();
                let report = pf.update(&sensor, &world.z, &mut rng).unwrap();
                black_box(report);
            })
        });
        if resampling == Resampling::Systematic {
            // Breakdown of the default step (on a copy: prediction without updates spreads
            // the cloud, which must not leak into the tracking check below).
            let snapshot = pf.clone();
            group.bench_function("predict_500_particles", |b| {
                b.iter(|| pf.predict(&model, &u, &mut rng).unwrap())
            });
            let z = sensor.measure(&pf.mean());
            let no_resampling =
                ParticleFilterOptions { policy: estimators::ResamplePolicy::Never, ..options };
            let mut weighted = ParticleFilter::new(pf.mixture().clone(), no_resampling).unwrap();
            group.bench_function("reweight_500_particles_4_ranges", |b| {
                b.iter(|| black_box(weighted.update(&sensor, &z, &mut rng).unwrap()))
            });
            group.bench_function("resample_500_particles_systematic", |b| b.iter(|| pf.resample(&mut rng)));
            pf = snapshot;
        }
        // Sanity: after thousands of steps the filter still tracks the truth.
        assert!((pf.mean() - world.x).fixed_rows::<2>(0).norm() < 50.0, "PF lost track in the benchmark");
    }
    group.finish();
}

fn ekf(c: &mut Criterion) {
    let (model, sensor, x0, p0) = setup();
    let u = (60.0, 25f64.to_radians());
    let mut filter = ExtendedKalmanFilter::new(x0, p0).unwrap();
    let mut world = truth(&model, x0);
    c.bench_function("ekf/step_4_ranges", |b| {
        b.iter(|| {
            world.step(&model, &sensor, &u);
            filter.predict(&model, &u).unwrap();
            black_box(filter.update(&sensor, &world.z).unwrap());
        })
    });
    assert!((filter.mean() - world.x).fixed_rows::<2>(0).norm() < 50.0, "EKF lost track in the benchmark");
}

criterion_group!(benches, particle_filter, ekf);
criterion_main!(benches);
