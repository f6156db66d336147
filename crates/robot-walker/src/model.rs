//! The walking robot's motion model (1) and range sensor (2), as `estimators` models.
//!
//! (1)  x' = x + u_v cos(phi + u_phi) + w_x,  y' = y + u_v sin(phi + u_phi) + w_y,
//!      phi' = phi + u_phi + w_phi,  w ~ N(0, diag(sigma_x, sigma_y, sigma_phi)^2).
//! (2)  z_i = sqrt((x - x_i)^2 + (y - y_i)^2) + v_i for every landmark i, v_i ~ N(0, sigma_v^2).
//!
//! The heading is not wrapped by the transition: a wrapped state would make the mean and the
//! covariance of a belief near +-pi meaningless. Angles are compared wrapped where it matters
//! (the value function's heading error).

use crate::error::{Error, Result};
use crate::geometry::Point;
use estimators::nalgebra::{DMatrix, DVector, Matrix3};
use estimators::{MeasurementModel, MeasurementNoise, TransitionModel, Vector};

/// One control input: a step of `step` mm after turning by `turn` rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkerInput {
    /// Step length u_v (mm).
    pub step: f64,
    /// Rotation u_phi applied before the step (rad).
    pub turn: f64,
}

impl WalkerInput {
    /// An input of `step` mm after a turn of `turn` rad.
    pub fn new(step: f64, turn: f64) -> Self {
        Self { step, turn }
    }
}

/// The motion model (1) with additive Gaussian noise of diagonal covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkerTransition {
    noise_std: Vector<3>,
}

impl WalkerTransition {
    /// The model with per-step noise standard deviations `[sigma_x mm, sigma_y mm, sigma_phi rad]`.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] unless all three are finite and positive.
    ///
    /// ```
    /// use estimators::{TransitionModel, Vector};
    /// use robot_walker::model::{WalkerInput, WalkerTransition};
    /// let model = WalkerTransition::new(Vector::<3>::new(3.5, 3.5, 1f64.to_radians()))?;
    /// let next = model.transition(&Vector::<3>::zeros(), &WalkerInput::new(60.0, 0.0), &Vector::<3>::zeros());
    /// assert_eq!(next, Vector::<3>::new(60.0, 0.0, 0.0));
    /// # Ok::<(), robot_walker::Error>(())
    /// ```
    pub fn new(noise_std: Vector<3>) -> Result<Self> {
        if noise_std.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::InvalidArgument {
                name: "process noise std",
                reason: format!("must be finite and positive, got {noise_std:?}"),
            });
        }
        Ok(Self { noise_std })
    }

    /// The per-step noise standard deviations (mm, mm, rad).
    pub fn noise_std(&self) -> Vector<3> {
        self.noise_std
    }

    /// The noise-free next state.
    pub fn mean_transition(&self, x: &Vector<3>, u: &WalkerInput) -> Vector<3> {
        nominal_step(x, u)
    }
}

/// The noise-free motion (1) of the paper: turn by `u.turn`, then step `u.step` along the new
/// heading.
pub fn nominal_step(x: &Vector<3>, u: &WalkerInput) -> Vector<3> {
    let heading = x[2] + u.turn;
    Vector::<3>::new(x[0] + u.step * heading.cos(), x[1] + u.step * heading.sin(), heading)
}

impl TransitionModel<3, 3> for WalkerTransition {
    type Input = WalkerInput;

    fn transition(&self, x: &Vector<3>, u: &WalkerInput, w: &Vector<3>) -> Vector<3> {
        self.mean_transition(x, u) + w
    }

    fn noise_covariance(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&self.noise_std.component_mul(&self.noise_std))
    }

    fn jacobian_state(&self, x: &Vector<3>, u: &WalkerInput, _w: &Vector<3>) -> Matrix3<f64> {
        let heading = x[2] + u.turn;
        let (sin, cos) = heading.sin_cos();
        Matrix3::new(1.0, 0.0, -u.step * sin, 0.0, 1.0, u.step * cos, 0.0, 0.0, 1.0)
    }

    fn jacobian_noise(&self, _x: &Vector<3>, _u: &WalkerInput, _w: &Vector<3>) -> Matrix3<f64> {
        Matrix3::identity()
    }
}

/// The range sensor (2): one range per landmark, independent Gaussian noise of equal std.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeSensor {
    landmarks: Vec<Point>,
    noise_std: f64,
}

impl RangeSensor {
    /// Ranges to `landmarks` (mm) with noise standard deviation `noise_std` (mm).
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for no landmarks, a non-finite landmark or a std that is not
    /// finite and positive.
    ///
    /// ```
    /// use estimators::{MeasurementModel, Vector};
    /// use robot_walker::{geometry::Point, model::RangeSensor};
    /// let sensor = RangeSensor::new(vec![Point::new(30.0, 40.0), Point::new(0.0, -10.0)], 5.0)?;
    /// let z = sensor.measure(&Vector::<3>::new(0.0, 0.0, 1.0));
    /// assert_eq!((z[0], z[1]), (50.0, 10.0));
    /// # Ok::<(), robot_walker::Error>(())
    /// ```
    pub fn new(landmarks: Vec<Point>, noise_std: f64) -> Result<Self> {
        if landmarks.is_empty() {
            return Err(Error::InvalidArgument {
                name: "landmarks",
                reason: "at least one is needed".into(),
            });
        }
        if let Some(i) = landmarks.iter().position(|l| !(l.x.is_finite() && l.y.is_finite())) {
            return Err(Error::InvalidArgument {
                name: "landmarks",
                reason: format!("landmark {i} is not finite"),
            });
        }
        if !(noise_std.is_finite() && noise_std > 0.0) {
            return Err(Error::InvalidArgument {
                name: "measurement noise std",
                reason: format!("must be finite and positive, got {noise_std}"),
            });
        }
        Ok(Self { landmarks, noise_std })
    }

    /// The landmarks (mm).
    pub fn landmarks(&self) -> &[Point] {
        &self.landmarks
    }

    /// The noise standard deviation of each range (mm).
    pub fn noise_std(&self) -> f64 {
        self.noise_std
    }
}

impl MeasurementModel<3> for RangeSensor {
    fn measurement_dim(&self) -> usize {
        self.landmarks.len()
    }

    fn measure_into(&self, x: &Vector<3>, out: &mut DVector<f64>) {
        for (o, l) in out.iter_mut().zip(&self.landmarks) {
            *o = (x[0] - l.x).hypot(x[1] - l.y);
        }
    }

    fn noise(&self) -> MeasurementNoise {
        MeasurementNoise::Diagonal(DVector::from_element(self.landmarks.len(), self.noise_std))
    }

    /// Row i is the unit vector from landmark i to the robot (zero at the landmark itself, where
    /// the range is not differentiable); the heading column is zero.
    fn jacobian(&self, x: &Vector<3>) -> DMatrix<f64> {
        let mut jac = DMatrix::zeros(self.landmarks.len(), 3);
        for (i, l) in self.landmarks.iter().enumerate() {
            let (dx, dy) = (x[0] - l.x, x[1] - l.y);
            let r = dx.hypot(dy);
            if r > 0.0 {
                jac[(i, 0)] = dx / r;
                jac[(i, 1)] = dy / r;
            }
        }
        jac
    }
}
