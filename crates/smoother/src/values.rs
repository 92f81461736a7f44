//! Keys and the store of variable values.
//!
//! Every variable is updated by a right retraction `x (+) delta`, with
//! `delta` in `R^D` (`D` the variable's tangent dimension): a pose `x`
//! moves to `x * Exp(delta)` (tangent `[x, y, theta]` for SE2, `[omega, v]`
//! for SE3) and a point `p` to `p + delta` (world frame, metres).
//!
//! # Keys
//!
//! The built-in variables (SE2, SE3, Point2, Point3) are keyed by
//! [`VarId`]: [`X`]`(i)` for pose `i`, [`L`]`(j)` for landmark `j`. Variables
//! of any other type are keyed by a [`Symbol`], a letter and an index
//! (`Symbol::new('b', 0)`, written `b0`), which lives in its own key space:
//! no symbol is equal to a pose or landmark key. [`Key`] is either kind;
//! factors that touch a user variable name their variables by [`Key`].
//!
//! # Adding a variable type
//!
//! Implement [`Variable<D>`] for a `Copy` type: [`Variable::oplus`] is the
//! right retraction `x (+) delta` (document its tangent order and units),
//! [`Variable::all_finite`] says whether every number of the value is
//! finite. Leave [`Variable::from_value`] at its default: only the built-in
//! types are views of a [`Value`]. A scalar clock bias in seconds, for
//! instance, retracts as `b + delta[0]`; a heading offset in SO2 as
//! `R * Exp(delta[0])`.
//!
//! Store a value with [`Values::insert_variable`] under a [`Symbol`], read
//! it back with [`Values::variable`], and write factors on it with
//! [`crate::UnaryResidual`] / [`crate::BinaryResidual`] whose `Var` (or `A`,
//! `B`) is the new type, wrapped in a [`crate::UnaryFactor`] or
//! [`crate::BinaryFactor`] keyed by [`Key`] and added with
//! [`crate::Problem::add_keyed_factor`]. The batch solvers, the linear
//! solvers and [`crate::marginals`] then treat the variable like a built-in
//! one; its marginal covariance is in the tangent space of `oplus`.
//!
//! ```
//! use diptych_smoother::{Symbol, Values, Variable};
//! use nalgebra::Vector1;
//!
//! /// A receiver's clock bias in seconds; `b (+) d = b + d`.
//! #[derive(Clone, Copy, Debug, PartialEq)]
//! struct ClockBias(f64);
//!
//! impl Variable<1> for ClockBias {
//!     fn oplus(&self, delta: &Vector1<f64>) -> Self {
//!         Self(self.0 + delta[0])
//!     }
//!     fn all_finite(&self) -> bool {
//!         self.0.is_finite()
//!     }
//! }
//!
//! let mut values = Values::new();
//! values.insert_variable(Symbol::new('b', 0), ClockBias(0.01))?;
//! assert_eq!(
//!     values.variable::<ClockBias, 1>(Symbol::new('b', 0)),
//!     Some(&ClockBias(0.01))
//! );
//! assert!(values.insert_variable(Symbol::new('b', 1), ClockBias(f64::NAN)).is_err());
//! # Ok::<(), diptych_smoother::SmootherError>(())
//! ```
//!
//! The store keeps the built-in variables in slots `0..n` (insertion order)
//! and the user variables after them (insertion order), so inserting a new
//! built-in variable moves the slots of the user variables by one. The
//! [`VarId`]-keyed methods ([`Values::get`], [`Values::iter`],
//! [`Values::at`], [`Values::key_at`], [`Values::to_map`]) see only the
//! built-in variables; [`Values::len`] counts every variable.

use diptych_core::{Value, VarId};
use diptych_geometry::{LieGroup, Se2, Se3};
use nalgebra::{SVector, Vector2, Vector3};
use std::any::Any;
use std::collections::{BTreeMap, HashMap};

/// The key of robot pose `i`.
#[allow(non_snake_case)]
pub fn X(i: u64) -> VarId {
    VarId::Pose(i)
}

/// The key of landmark `j`.
#[allow(non_snake_case)]
pub fn L(j: u64) -> VarId {
    VarId::Landmark(j)
}

/// The key of a user variable: a letter naming its kind and an index, as
/// GTSAM's `Symbol('b', 0)`; displayed as `b0`.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub struct Symbol {
    /// The letter.
    pub tag: char,
    /// The index.
    pub index: u64,
}

impl Symbol {
    /// The symbol `tag` `index`.
    pub fn new(tag: char, index: u64) -> Self {
        Self { tag, index }
    }
}

impl std::fmt::Display for Symbol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}{}", self.tag, self.index)
    }
}

/// Any variable's key: a built-in pose or landmark, or a user [`Symbol`].
///
/// Displayed as `Pose(3)`, `Landmark(7)` or `b0`. Built-in keys order
/// before user keys.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum Key {
    /// A built-in pose or landmark.
    Var(VarId),
    /// A user variable.
    User(Symbol),
}

impl Key {
    /// The user key `tag` `index`.
    pub fn user(tag: char, index: u64) -> Self {
        Self::User(Symbol::new(tag, index))
    }
    /// The built-in key, if this is one.
    pub fn var(self) -> Option<VarId> {
        match self {
            Self::Var(v) => Some(v),
            Self::User(_) => None,
        }
    }
}

impl From<VarId> for Key {
    fn from(v: VarId) -> Self {
        Self::Var(v)
    }
}

impl From<Symbol> for Key {
    fn from(s: Symbol) -> Self {
        Self::User(s)
    }
}

impl PartialEq<VarId> for Key {
    fn eq(&self, other: &VarId) -> bool {
        *self == Key::Var(*other)
    }
}

impl std::fmt::Display for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Var(v) => write!(f, "{v:?}"),
            Self::User(s) => write!(f, "{s}"),
        }
    }
}

/// Tangent dimension of a value: 3 (SE2), 6 (SE3), 2 (Point2), 3 (Point3).
pub fn tangent_dim(value: &Value) -> usize {
    match value {
        Value::Pose2(_) => 3,
        Value::Pose3(_) => 6,
        Value::Point2(_) => 2,
        Value::Point3(_) => 3,
    }
}

/// Whether every number of a value is finite.
pub fn is_finite(value: &Value) -> bool {
    match value {
        Value::Pose2(p) => p.all_finite(),
        Value::Pose3(p) => p.all_finite(),
        Value::Point2(p) => p.all_finite(),
        Value::Point3(p) => p.all_finite(),
    }
}

/// `value (+) delta`: the right retraction; `delta.len()` must equal
/// [`tangent_dim`] of the value.
pub fn retract(value: &Value, delta: &[f64]) -> Value {
    match value {
        Value::Pose2(p) => Value::Pose2(p.retract(&SVector::<f64, 3>::from_column_slice(delta))),
        Value::Pose3(p) => Value::Pose3(p.retract(&SVector::<f64, 6>::from_column_slice(delta))),
        Value::Point2(p) => Value::Point2(p + Vector2::from_column_slice(delta)),
        Value::Point3(p) => Value::Point3(p + Vector3::from_column_slice(delta)),
    }
}

/// A variable type: the built-in SE2, SE3, Point2 and Point3, or a user
/// type (see the [module documentation](self)).
///
/// `D` is the tangent dimension (at least 1). Jacobians of factors on the
/// type are taken with respect to `delta` in [`Variable::oplus`] at
/// `delta = 0`, and its marginal covariance is over the same `delta`.
pub trait Variable<const D: usize>:
    Copy + std::fmt::Debug + PartialEq + Send + Sync + 'static
{
    /// The typed view of a stored built-in value, or `None` if the value
    /// has another type. User types keep the default, `None`.
    fn from_value(value: &Value) -> Option<&Self> {
        let _ = value;
        None
    }
    /// The right retraction `self (+) delta`, `delta` in the type's tangent
    /// space (`x * Exp(delta)` for a Lie group, `x + delta` for a vector).
    fn oplus(&self, delta: &SVector<f64, D>) -> Self;
    /// Whether every number of the value is finite.
    fn all_finite(&self) -> bool;
}

impl Variable<3> for Se2 {
    fn from_value(value: &Value) -> Option<&Self> {
        match value {
            Value::Pose2(p) => Some(p),
            _ => None,
        }
    }
    fn oplus(&self, delta: &SVector<f64, 3>) -> Self {
        self.retract(delta)
    }
    fn all_finite(&self) -> bool {
        self.translation.iter().all(|v| v.is_finite())
            && self.rotation.0.re.is_finite()
            && self.rotation.0.im.is_finite()
    }
}

impl Variable<6> for Se3 {
    fn from_value(value: &Value) -> Option<&Self> {
        match value {
            Value::Pose3(p) => Some(p),
            _ => None,
        }
    }
    fn oplus(&self, delta: &SVector<f64, 6>) -> Self {
        self.retract(delta)
    }
    fn all_finite(&self) -> bool {
        self.translation.iter().all(|v| v.is_finite())
            && self.rotation.0.coords.iter().all(|v| v.is_finite())
    }
}

impl Variable<2> for Vector2<f64> {
    fn from_value(value: &Value) -> Option<&Self> {
        match value {
            Value::Point2(p) => Some(p),
            _ => None,
        }
    }
    fn oplus(&self, delta: &SVector<f64, 2>) -> Self {
        self + delta
    }
    fn all_finite(&self) -> bool {
        self.iter().all(|v| v.is_finite())
    }
}

impl Variable<3> for Vector3<f64> {
    fn from_value(value: &Value) -> Option<&Self> {
        match value {
            Value::Point3(p) => Some(p),
            _ => None,
        }
    }
    fn oplus(&self, delta: &SVector<f64, 3>) -> Self {
        self + delta
    }
    fn all_finite(&self) -> bool {
        self.iter().all(|v| v.is_finite())
    }
}

/// The object-safe form of a stored user variable.
pub(crate) trait AnyVariable: std::fmt::Debug + Send + Sync {
    /// The value, for downcasting to its type.
    fn as_any(&self) -> &dyn Any;
    /// Tangent dimension.
    fn dim(&self) -> usize;
    /// Whether every number is finite.
    fn all_finite(&self) -> bool;
    /// `self = self (+) delta`; `delta.len()` is [`AnyVariable::dim`].
    fn oplus_in_place(&mut self, delta: &[f64]);
    /// A boxed copy.
    fn clone_box(&self) -> Box<dyn AnyVariable>;
    /// Whether `other` holds the same type and an equal value.
    fn eq_dyn(&self, other: &dyn AnyVariable) -> bool;
}

/// A user value with its tangent dimension.
#[derive(Debug)]
struct Erased<V, const D: usize>(V);

impl<V: Variable<D>, const D: usize> AnyVariable for Erased<V, D> {
    fn as_any(&self) -> &dyn Any {
        &self.0
    }
    fn dim(&self) -> usize {
        D
    }
    fn all_finite(&self) -> bool {
        self.0.all_finite()
    }
    fn oplus_in_place(&mut self, delta: &[f64]) {
        self.0 = self.0.oplus(&SVector::<f64, D>::from_column_slice(delta));
    }
    fn clone_box(&self) -> Box<dyn AnyVariable> {
        Box::new(Erased::<V, D>(self.0))
    }
    fn eq_dyn(&self, other: &dyn AnyVariable) -> bool {
        other.as_any().downcast_ref::<V>() == Some(&self.0)
    }
}

impl Clone for Box<dyn AnyVariable> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

impl PartialEq for Box<dyn AnyVariable> {
    fn eq(&self, other: &Self) -> bool {
        self.eq_dyn(other.as_ref())
    }
}

/// What a slot holds.
#[derive(Clone, Copy)]
pub(crate) enum Entry<'a> {
    /// A built-in value.
    Builtin(&'a Value),
    /// A user variable.
    User(&'a dyn AnyVariable),
}

impl<'a> Entry<'a> {
    /// Tangent dimension.
    pub(crate) fn dim(&self) -> usize {
        match self {
            Entry::Builtin(v) => tangent_dim(v),
            Entry::User(u) => u.dim(),
        }
    }
    /// Whether every number is finite.
    pub(crate) fn all_finite(&self) -> bool {
        match self {
            Entry::Builtin(v) => is_finite(v),
            Entry::User(u) => u.all_finite(),
        }
    }
    /// The typed view, if the slot holds a `V`.
    pub(crate) fn typed<const D: usize, V: Variable<D>>(self) -> Option<&'a V> {
        match self {
            Entry::Builtin(v) => V::from_value(v),
            Entry::User(u) => u.as_any().downcast_ref::<V>(),
        }
    }
    /// Whether both hold the same type.
    pub(crate) fn same_type(&self, other: &Entry<'_>) -> bool {
        match (self, other) {
            (Entry::Builtin(a), Entry::Builtin(b)) => {
                std::mem::discriminant(*a) == std::mem::discriminant(*b)
            }
            (Entry::User(a), Entry::User(b)) => a.as_any().type_id() == b.as_any().type_id(),
            _ => false,
        }
    }
}

/// The values of all variables, addressed by key or by slot: the built-in
/// variables in insertion order, then the user variables in insertion
/// order (see the [module documentation](self)).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Values {
    keys: Vec<VarId>,
    values: Vec<Value>,
    slots: HashMap<VarId, usize>,
    user_keys: Vec<Symbol>,
    user_values: Vec<Box<dyn AnyVariable>>,
    user_slots: HashMap<Symbol, usize>,
}

impl Values {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
    }
    /// Inserts or replaces the value of `key`.
    pub fn insert(&mut self, key: VarId, value: Value) {
        match self.slots.get(&key) {
            Some(&slot) => self.values[slot] = value,
            None => {
                self.slots.insert(key, self.keys.len());
                self.keys.push(key);
                self.values.push(value);
            }
        }
    }
    /// Inserts or replaces the user variable `key` (of any [`Variable`]
    /// type, built-in types included). Fails, leaving the store unchanged,
    /// if a number of `value` is NaN or infinite.
    pub fn insert_variable<V: Variable<D>, const D: usize>(
        &mut self,
        key: Symbol,
        value: V,
    ) -> Result<(), crate::SmootherError> {
        const { assert!(D > 0, "a variable needs a tangent dimension of at least 1") };
        if !value.all_finite() {
            return Err(crate::SmootherError::NonFiniteKey {
                key: Key::User(key),
            });
        }
        let boxed: Box<dyn AnyVariable> = Box::new(Erased::<V, D>(value));
        match self.user_slots.get(&key) {
            Some(&i) => self.user_values[i] = boxed,
            None => {
                self.user_slots.insert(key, self.user_keys.len());
                self.user_keys.push(key);
                self.user_values.push(boxed);
            }
        }
        Ok(())
    }
    /// The value of `key`.
    pub fn get(&self, key: VarId) -> Option<&Value> {
        self.slots.get(&key).map(|&s| &self.values[s])
    }
    /// The value of `key` as a `V`, or `None` if `key` has no value or a
    /// value of another type.
    pub fn variable<V: Variable<D>, const D: usize>(&self, key: impl Into<Key>) -> Option<&V> {
        self.slot_of(key)
            .and_then(|s| self.entry(s).typed::<D, V>())
    }
    /// The slot of `key`.
    pub fn slot(&self, key: VarId) -> Option<usize> {
        self.slots.get(&key).copied()
    }
    /// The slot of `key`, built-in or user.
    pub fn slot_of(&self, key: impl Into<Key>) -> Option<usize> {
        match key.into() {
            Key::Var(v) => self.slot(v),
            Key::User(s) => self.user_slots.get(&s).map(|&i| self.keys.len() + i),
        }
    }
    /// Whether `key` has a value.
    pub fn contains(&self, key: impl Into<Key>) -> bool {
        self.slot_of(key).is_some()
    }
    /// The value in `slot`, which must hold a built-in variable
    /// (`slot < ` the number of built-in variables).
    pub fn at(&self, slot: usize) -> &Value {
        &self.values[slot]
    }
    /// The key in `slot`, which must hold a built-in variable.
    pub fn key_at(&self, slot: usize) -> VarId {
        self.keys[slot]
    }
    /// The key in `slot`, built-in or user; `None` past the end.
    pub fn key_of(&self, slot: usize) -> Option<Key> {
        match slot.checked_sub(self.keys.len()) {
            None => Some(Key::Var(self.keys[slot])),
            Some(i) => self.user_keys.get(i).map(|&s| Key::User(s)),
        }
    }
    /// The tangent dimension of the variable in `slot`; `None` past the end.
    pub fn dim_at(&self, slot: usize) -> Option<usize> {
        (slot < self.len()).then(|| self.entry(slot).dim())
    }
    /// Number of variables, built-in and user.
    pub fn len(&self) -> usize {
        self.keys.len() + self.user_keys.len()
    }
    /// Whether the store is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `(key, value)` pairs of the built-in variables in slot order.
    pub fn iter(&self) -> impl Iterator<Item = (VarId, &Value)> {
        self.keys.iter().copied().zip(self.values.iter())
    }
    /// Every key, built-in and user, in slot order.
    pub fn keys(&self) -> impl Iterator<Item = Key> + '_ {
        (self.keys.iter().copied().map(Key::Var)).chain(self.user_keys.iter().map(|&s| s.into()))
    }
    /// The SE2 pose of `key`, if it is one.
    pub fn pose2(&self, key: VarId) -> Option<Se2> {
        self.get(key).and_then(|v| Se2::from_value(v).copied())
    }
    /// The SE3 pose of `key`, if it is one.
    pub fn pose3(&self, key: VarId) -> Option<Se3> {
        self.get(key).and_then(|v| Se3::from_value(v).copied())
    }
    /// What `slot` holds; `slot` must be below [`Values::len`].
    pub(crate) fn entry(&self, slot: usize) -> Entry<'_> {
        match slot.checked_sub(self.keys.len()) {
            None => Entry::Builtin(&self.values[slot]),
            Some(i) => Entry::User(self.user_values[i].as_ref()),
        }
    }
    /// Replaces the built-in value in `slot`.
    pub(crate) fn set_at(&mut self, slot: usize, value: Value) {
        self.values[slot] = value;
    }
    /// Replaces the user value in `slot` by a copy of `value`.
    pub(crate) fn set_user_at(&mut self, slot: usize, value: &dyn AnyVariable) {
        self.user_values[slot - self.keys.len()] = value.clone_box();
    }
    /// Retracts the value in `slot` by `delta`.
    pub(crate) fn retract_at(&mut self, slot: usize, delta: &[f64]) {
        match slot.checked_sub(self.keys.len()) {
            None => self.values[slot] = retract(&self.values[slot], delta),
            Some(i) => self.user_values[i].oplus_in_place(delta),
        }
    }
    /// The built-in variables as an ordered map, e.g. to write a
    /// [`diptych_core::PoseGraph`].
    pub fn to_map(&self) -> BTreeMap<VarId, Value> {
        self.iter().map(|(k, v)| (k, *v)).collect()
    }
}

impl FromIterator<(VarId, Value)> for Values {
    fn from_iter<T: IntoIterator<Item = (VarId, Value)>>(iter: T) -> Self {
        let mut values = Values::new();
        for (k, v) in iter {
            values.insert(k, v);
        }
        values
    }
}
