//! Factors: a residual function, a Gaussian noise model and an optional
//! robust kernel, kept separate.
//!
//! Authors write a typed residual ([`UnaryResidual`], [`BinaryResidual`],
//! or [`NaryResidual`] for any number of variables) with a fixed residual
//! size `R` and analytic Jacobians with respect to the right perturbation
//! of each variable (see [`crate::values`]). Wrapping it in a
//! [`UnaryFactor`], [`BinaryFactor`] or [`NaryFactor`] with its noise gives
//! a [`GraphFactor`], the object-safe form the graph and the solvers use.
//!
//! A factor names its variables by [`Key`], whatever their types (see
//! [`crate::values`]), and is added with [`crate::Problem::add_factor`] or
//! passed to [`crate::isam2::Isam2::update`]. Evaluation reads the typed
//! values in place, for built-in and user types alike, without allocating.
//!
//! The cost of a factor is `0.5 * r^T Omega r = 0.5 * |R r|^2` with `R` the
//! upper-triangular square-root information, or `loss(|R r|)` under a
//! robust kernel.

use crate::kernel::RobustKernel;
use crate::values::{Key, Values, Variable};
use diptych_models::Gaussian;
use nalgebra::{SMatrix, SVector};

/// A residual on one variable of type `Self::Var` (tangent dimension `D`)
/// with `R` components.
pub trait UnaryResidual<const D: usize, const R: usize>: Send + Sync + std::fmt::Debug {
    /// The variable's type.
    type Var: Variable<D>;
    /// The residual `r(x)` and its Jacobian `d r(x (+) d) / d d` at `d = 0`.
    fn evaluate(&self, x: &Self::Var) -> (SVector<f64, R>, SMatrix<f64, R, D>);
    /// The residual alone; override when it is cheaper than [`UnaryResidual::evaluate`].
    fn residual(&self, x: &Self::Var) -> SVector<f64, R> {
        self.evaluate(x).0
    }
}

/// A residual on two variables of types `Self::A` and `Self::B` (tangent
/// dimensions `DA`, `DB`) with `R` components.
pub trait BinaryResidual<const DA: usize, const DB: usize, const R: usize>:
    Send + Sync + std::fmt::Debug
{
    /// The first variable's type.
    type A: Variable<DA>;
    /// The second variable's type.
    type B: Variable<DB>;
    /// The residual and its right Jacobians with respect to `a` and `b`.
    #[allow(clippy::type_complexity)]
    fn evaluate(
        &self,
        a: &Self::A,
        b: &Self::B,
    ) -> (SVector<f64, R>, SMatrix<f64, R, DA>, SMatrix<f64, R, DB>);
    /// The residual alone; override when it is cheaper than [`BinaryResidual::evaluate`].
    fn residual(&self, a: &Self::A, b: &Self::B) -> SVector<f64, R> {
        self.evaluate(a, b).0
    }
    /// Whether the residual measures against something known in the world
    /// frame (a range to a beacon at a known position, say), so that it
    /// fixes the gauge of its part of the graph as a prior does (see
    /// [`GraphFactor::is_absolute`]). Default: `false`, a relative
    /// measurement.
    fn fixes_gauge(&self) -> bool {
        false
    }
}

/// Why a factor could not be evaluated on the given values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResidualError {
    /// The variable at this position of the factor's keys has the wrong type.
    WrongType(usize),
}

/// The object-safe factor the graph stores.
///
/// Buffers are laid out as follows: the whitened residual has
/// [`GraphFactor::residual_dim`] entries; the whitened Jacobian is
/// column-major with `residual_dim` rows and one block of columns per key,
/// in key order, each as wide as the key's tangent dimension.
pub trait GraphFactor: Send + Sync + std::fmt::Debug {
    /// The variables this factor depends on.
    fn keys(&self) -> &[Key];
    /// Tangent dimension expected for each key, in key order.
    fn key_dims(&self) -> &[usize];
    /// Number of residual components.
    fn residual_dim(&self) -> usize;
    /// The robust kernel, if any.
    fn kernel(&self) -> Option<&RobustKernel>;
    /// Writes the whitened residual `R r` for the variables in `slots` of `values`.
    fn whitened_residual(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
    ) -> Result<(), ResidualError>;
    /// Writes the whitened residual and the whitened Jacobian `R J`.
    fn linearize(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), ResidualError>;

    /// Whether the factor fixes the gauge of its part of the graph: by
    /// default, whether it depends on exactly one variable (a prior-like,
    /// absolute factor); a [`BinaryFactor`] asks its residual
    /// ([`BinaryResidual::fixes_gauge`]).
    fn is_absolute(&self) -> bool {
        self.keys().len() == 1
    }
    /// The factor's cost `0.5 |R r|^2`, or `loss(|R r|)` under its kernel.
    fn cost_from_whitened(&self, whitened: &[f64]) -> f64 {
        let e2: f64 = whitened.iter().map(|v| v * v).sum();
        match self.kernel() {
            Some(k) => k.loss(e2),
            None => 0.5 * e2,
        }
    }
}

/// The variable at `position` of a factor's `slots` as a `V`.
fn typed<'v, const D: usize, V: Variable<D>>(
    values: &'v Values,
    slots: &[usize],
    position: usize,
) -> Result<&'v V, ResidualError> {
    slots
        .get(position)
        .filter(|&&slot| slot < values.len())
        .and_then(|&slot| values.stored(slot).typed::<D, V>())
        .ok_or(ResidualError::WrongType(position))
}

/// A [`UnaryResidual`] on one variable with its noise and optional kernel.
#[derive(Debug, Clone)]
pub struct UnaryFactor<T, const D: usize, const R: usize> {
    key: [Key; 1],
    residual: T,
    /// The noise's upper-triangular square-root information `R`; the
    /// factor keeps only what whitening needs (not the whole [`Gaussian`]).
    sqrt_information: SMatrix<f64, R, R>,
    kernel: Option<RobustKernel>,
}

impl<T: UnaryResidual<D, R>, const D: usize, const R: usize> UnaryFactor<T, D, R> {
    /// A factor on `key`.
    pub fn new(key: impl Into<Key>, residual: T, noise: Gaussian<R>) -> Self {
        Self {
            key: [key.into()],
            residual,
            sqrt_information: *noise.sqrt_information(),
            kernel: None,
        }
    }
    /// The same factor under a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = Some(kernel);
        self
    }
    /// The same factor under `kernel` if it is `Some`.
    pub fn with_optional_kernel(mut self, kernel: Option<RobustKernel>) -> Self {
        self.kernel = kernel;
        self
    }
    /// The residual function.
    pub fn residual_fn(&self) -> &T {
        &self.residual
    }
    /// The upper-triangular square-root information `R` of the noise
    /// (`R^T R = Omega`) that whitens the residual and the Jacobians.
    pub fn sqrt_information(&self) -> &SMatrix<f64, R, R> {
        &self.sqrt_information
    }
}

impl<T: UnaryResidual<D, R>, const D: usize, const R: usize> GraphFactor for UnaryFactor<T, D, R> {
    fn keys(&self) -> &[Key] {
        &self.key
    }
    fn key_dims(&self) -> &[usize] {
        &[D]
    }
    fn residual_dim(&self) -> usize {
        R
    }
    fn kernel(&self) -> Option<&RobustKernel> {
        self.kernel.as_ref()
    }
    fn whitened_residual(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
    ) -> Result<(), ResidualError> {
        let x = typed::<D, T::Var>(values, slots, 0)?;
        residual.copy_from_slice((self.sqrt_information * self.residual.residual(x)).as_slice());
        Ok(())
    }
    fn linearize(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), ResidualError> {
        let x = typed::<D, T::Var>(values, slots, 0)?;
        let (r, j) = self.residual.evaluate(x);
        residual.copy_from_slice((self.sqrt_information * r).as_slice());
        jacobian.copy_from_slice((self.sqrt_information * j).as_slice());
        Ok(())
    }
}

/// A [`BinaryResidual`] on two variables with its noise and optional kernel.
#[derive(Debug, Clone)]
pub struct BinaryFactor<T, const DA: usize, const DB: usize, const R: usize> {
    keys: [Key; 2],
    residual: T,
    /// The noise's upper-triangular square-root information `R`; the
    /// factor keeps only what whitening needs (not the whole [`Gaussian`]).
    sqrt_information: SMatrix<f64, R, R>,
    kernel: Option<RobustKernel>,
}

impl<T: BinaryResidual<DA, DB, R>, const DA: usize, const DB: usize, const R: usize>
    BinaryFactor<T, DA, DB, R>
{
    /// A factor on `(a, b)`.
    pub fn new(a: impl Into<Key>, b: impl Into<Key>, residual: T, noise: Gaussian<R>) -> Self {
        Self {
            keys: [a.into(), b.into()],
            residual,
            sqrt_information: *noise.sqrt_information(),
            kernel: None,
        }
    }
    /// The same factor under a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = Some(kernel);
        self
    }
    /// The same factor under `kernel` if it is `Some`.
    pub fn with_optional_kernel(mut self, kernel: Option<RobustKernel>) -> Self {
        self.kernel = kernel;
        self
    }
    /// The residual function.
    pub fn residual_fn(&self) -> &T {
        &self.residual
    }
    /// The upper-triangular square-root information `R` of the noise
    /// (`R^T R = Omega`) that whitens the residual and the Jacobians.
    pub fn sqrt_information(&self) -> &SMatrix<f64, R, R> {
        &self.sqrt_information
    }
}

impl<T: BinaryResidual<DA, DB, R>, const DA: usize, const DB: usize, const R: usize> GraphFactor
    for BinaryFactor<T, DA, DB, R>
{
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn key_dims(&self) -> &[usize] {
        &[DA, DB]
    }
    fn residual_dim(&self) -> usize {
        R
    }
    fn kernel(&self) -> Option<&RobustKernel> {
        self.kernel.as_ref()
    }
    fn whitened_residual(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
    ) -> Result<(), ResidualError> {
        let a = typed::<DA, T::A>(values, slots, 0)?;
        let b = typed::<DB, T::B>(values, slots, 1)?;
        residual.copy_from_slice((self.sqrt_information * self.residual.residual(a, b)).as_slice());
        Ok(())
    }
    fn linearize(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), ResidualError> {
        let a = typed::<DA, T::A>(values, slots, 0)?;
        let b = typed::<DB, T::B>(values, slots, 1)?;
        let (r, ja, jb) = self.residual.evaluate(a, b);
        residual.copy_from_slice((self.sqrt_information * r).as_slice());
        let (left, right) = jacobian.split_at_mut(R * DA);
        left.copy_from_slice((self.sqrt_information * ja).as_slice());
        right.copy_from_slice((self.sqrt_information * jb).as_slice());
        Ok(())
    }
    fn is_absolute(&self) -> bool {
        self.residual.fixes_gauge()
    }
}

/// A residual on any number of variables, of any types, with `R`
/// components: what [`UnaryResidual`] and [`BinaryResidual`] are for one
/// and two, without writing the object-safe [`GraphFactor`] by hand.
/// Wrapped in an [`NaryFactor`], which names the variables and their
/// types.
///
/// [`NaryResidual::evaluate`] reads the variable at position `i` (in the
/// order the factor names them) with [`Vars::get`] and writes its
/// Jacobian `d r(x_i (+) d) / d d` at `d = 0` with [`Jacobians::set`]; a
/// block it does not set is zero.
pub trait NaryResidual<const R: usize>: Send + Sync + std::fmt::Debug {
    /// The residual at `vars`, and, when `jacobians` is given, its
    /// Jacobian block for each variable.
    fn evaluate(
        &self,
        vars: &Vars<'_>,
        jacobians: Option<&mut Jacobians<'_, R>>,
    ) -> Result<SVector<f64, R>, ResidualError>;
    /// Whether the residual fixes the gauge of its part of the graph (see
    /// [`BinaryResidual::fixes_gauge`]). Default: `false`.
    fn fixes_gauge(&self) -> bool {
        false
    }
}

/// The variables of an [`NaryFactor`] being evaluated, by position.
#[derive(Clone, Copy)]
pub struct Vars<'a> {
    values: &'a Values,
    slots: &'a [usize],
}

impl<'a> Vars<'a> {
    /// The variable at `position` as a `V`; [`ResidualError::WrongType`] if it
    /// has another type.
    pub fn get<V: Variable<D>, const D: usize>(
        &self,
        position: usize,
    ) -> Result<&'a V, ResidualError> {
        typed::<D, V>(self.values, self.slots, position)
    }
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.slots.len()
    }
    /// Whether the factor has no variable.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }
}

/// Where an [`NaryResidual`] writes its Jacobian blocks: `R` rows, one
/// block of columns per variable in position order, column-major.
pub struct Jacobians<'a, const R: usize> {
    buffer: &'a mut [f64],
    dims: &'a [usize],
}

impl<const R: usize> Jacobians<'_, R> {
    /// Sets the Jacobian block of the variable at `position`;
    /// [`ResidualError::WrongType`] if that variable's tangent dimension is not
    /// `D`.
    pub fn set<const D: usize>(
        &mut self,
        position: usize,
        block: &SMatrix<f64, R, D>,
    ) -> Result<(), ResidualError> {
        if self.dims.get(position) != Some(&D) {
            return Err(ResidualError::WrongType(position));
        }
        let start = R * self.dims[..position].iter().sum::<usize>();
        self.buffer[start..start + R * D].copy_from_slice(block.as_slice());
        Ok(())
    }
}

/// An [`NaryResidual`] on the variables named by [`NaryFactor::with`],
/// with its noise and optional kernel.
///
/// ```
/// use diptych_smoother::factor::{ResidualError, Jacobians, NaryFactor, NaryResidual, Vars};
/// use diptych_smoother::{GraphFactor, L, Values, X};
/// use diptych_geometry::{LieGroup, Se2};
/// use diptych_models::Gaussian;
/// use nalgebra::{Matrix1x2, Matrix1x3, Vector1, Vector2};
///
/// /// The distance from a planar pose to a landmark, `r = |l - t| - z`.
/// #[derive(Debug)]
/// struct Distance(f64);
///
/// impl NaryResidual<1> for Distance {
///     fn evaluate(
///         &self,
///         vars: &Vars<'_>,
///         jacobians: Option<&mut Jacobians<'_, 1>>,
///     ) -> Result<Vector1<f64>, ResidualError> {
///         let pose = vars.get::<Se2, 3>(0)?;
///         let landmark = vars.get::<Vector2<f64>, 2>(1)?;
///         let d = landmark - pose.translation;
///         let u = d / d.norm();
///         if let Some(j) = jacobians {
///             // t moves by R [dx, dy]; l by its own delta.
///             let g = -u.transpose() * pose.rotation.matrix();
///             j.set(0, &Matrix1x3::new(g[0], g[1], 0.0))?;
///             j.set(1, &Matrix1x2::new(u.x, u.y))?;
///         }
///         Ok(Vector1::new(d.norm() - self.0))
///     }
/// }
///
/// let factor = NaryFactor::new(Distance(2.0), Gaussian::from_sigmas([0.1]).unwrap())
///     .with::<Se2, 3>(X(0))
///     .with::<Vector2<f64>, 2>(L(0));
/// assert_eq!(factor.keys(), &[X(0), L(0)]);
/// let mut values = Values::new();
/// values.insert(X(0), Se2::identity())?;
/// values.insert(L(0), Vector2::new(3.0, 0.0))?;
/// let mut r = [0.0];
/// factor.whitened_residual(&values, &[0, 1], &mut r).unwrap();
/// assert!((r[0] - 10.0).abs() < 1e-12); // (3 - 2) / 0.1
/// # Ok::<(), diptych_smoother::SmootherError>(())
/// ```
#[derive(Debug, Clone)]
pub struct NaryFactor<T, const R: usize> {
    keys: Vec<Key>,
    dims: Vec<usize>,
    residual: T,
    /// The noise's upper-triangular square-root information `R`.
    sqrt_information: SMatrix<f64, R, R>,
    kernel: Option<RobustKernel>,
}

impl<T: NaryResidual<R>, const R: usize> NaryFactor<T, R> {
    /// A factor of `residual` under `noise`, on no variable yet.
    pub fn new(residual: T, noise: Gaussian<R>) -> Self {
        Self {
            keys: Vec::new(),
            dims: Vec::new(),
            residual,
            sqrt_information: *noise.sqrt_information(),
            kernel: None,
        }
    }
    /// The same factor with `key`, a variable of type `V`, at the next
    /// position.
    pub fn with<V: Variable<D>, const D: usize>(mut self, key: impl Into<Key>) -> Self {
        self.keys.push(key.into());
        self.dims.push(D);
        self
    }
    /// The same factor under a robust kernel.
    pub fn with_kernel(mut self, kernel: RobustKernel) -> Self {
        self.kernel = Some(kernel);
        self
    }
    /// The residual function.
    pub fn residual_fn(&self) -> &T {
        &self.residual
    }

    /// Whitens `r` in place.
    fn whiten(&self, r: &SVector<f64, R>, out: &mut [f64]) {
        out.copy_from_slice((self.sqrt_information * r).as_slice());
    }
}

impl<T: NaryResidual<R>, const R: usize> GraphFactor for NaryFactor<T, R> {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn key_dims(&self) -> &[usize] {
        &self.dims
    }
    fn residual_dim(&self) -> usize {
        R
    }
    fn kernel(&self) -> Option<&RobustKernel> {
        self.kernel.as_ref()
    }
    fn whitened_residual(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
    ) -> Result<(), ResidualError> {
        let r = self.residual.evaluate(&Vars { values, slots }, None)?;
        self.whiten(&r, residual);
        Ok(())
    }
    fn linearize(
        &self,
        values: &Values,
        slots: &[usize],
        residual: &mut [f64],
        jacobian: &mut [f64],
    ) -> Result<(), ResidualError> {
        jacobian.fill(0.0);
        let mut blocks = Jacobians::<R> {
            buffer: jacobian,
            dims: &self.dims,
        };
        let r = self
            .residual
            .evaluate(&Vars { values, slots }, Some(&mut blocks))?;
        self.whiten(&r, residual);
        for column in jacobian.chunks_exact_mut(R) {
            let c = SVector::<f64, R>::from_column_slice(column);
            column.copy_from_slice((self.sqrt_information * c).as_slice());
        }
        Ok(())
    }
    fn is_absolute(&self) -> bool {
        self.keys.len() == 1 || self.residual.fixes_gauge()
    }
}
