//! Keys and the store of variable values.
//!
//! Every variable is updated by a right retraction `x (+) delta`, with
//! `delta` in `R^D` (`D` the variable's tangent dimension): a pose `x`
//! moves to `x * Exp(delta)` (tangent `[x, y, theta]` for SE2, `[omega, v]`
//! for SE3) and a point `p` to `p + delta` (world frame, metres).
//!
//! # Keys
//!
//! Every variable, of a built-in type or not, is named by one [`Key`]: a
//! letter and an index, as GTSAM's `Symbol` (`Key::new('b', 0)`, written
//! `b0`). [`X`]`(i)` is the key of pose `i` (`x<i>`) and [`L`]`(j)` that of
//! landmark `j` (`l<j>`); a pose graph's [`VarId`]s convert into them
//! (`Key::from(VarId::Pose(3)) == X(3)`), and [`Key::var_id`] converts
//! back. One key type rather than a pose/landmark enum plus a user kind
//! keeps one key space: a factor, a value, a marginal and an error name any
//! variable the same way, and a new variable type needs no new kind of
//! key. [`VarId`] stays the identity of a variable in a data file; it is
//! only converted at the edges ([`crate::Problem::from_graph`],
//! [`Values::to_map`]).
//!
//! # Variable types
//!
//! The built-in types (`Se2`, `Se3`, `Vector2<f64>` and `Vector3<f64>` for
//! planar and spatial points) and user types alike implement
//! [`Variable<D>`]; [`Values::insert`] stores any of them and
//! [`Values::get`] reads it back typed. To add a type, implement
//! [`Variable<D>`] for a `Copy` type: [`Variable::oplus`] is the right
//! retraction `x (+) delta` (document its tangent order and units),
//! [`Variable::all_finite`] says whether every number of the value is
//! finite. Leave [`Variable::from_value`] and [`Variable::to_value`] at
//! their defaults: only the built-in types are views of a [`Value`]. A
//! scalar clock bias in seconds, for instance, retracts as `b + delta[0]`;
//! a heading offset in SO2 as `R * Exp(delta[0])`. Factors on it are
//! written as for the built-in types (see [`crate::factor`]); the batch
//! solvers, iSAM2 and the marginals treat it like a built-in one, and its
//! marginal covariance is in the tangent space of `oplus`.
//!
//! ```
//! use diptych_smoother::{Key, Values, Variable, X};
//! use diptych_geometry::Se2;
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
//! values.insert(X(0), Se2::new(1.0, 2.0, 0.5))?;
//! values.insert(Key::new('b', 0), ClockBias(0.01))?;
//! assert_eq!(values.get::<ClockBias, 1>(Key::new('b', 0)), Some(&ClockBias(0.01)));
//! assert_eq!(values.get::<Se2, 3>(X(0)).map(|p| p.x()), Some(1.0));
//! assert_eq!(values.get::<ClockBias, 1>(X(0)), None); // another type
//! assert!(values.insert(Key::new('b', 1), ClockBias(f64::NAN)).is_err());
//! # Ok::<(), diptych_smoother::SmootherError>(())
//! ```
//!
//! The store keeps the variables in slots `0..n` in insertion order.

use crate::error::SmootherError;
use diptych_core::{Value, VarId};
use diptych_geometry::{LieGroup, Se2, Se3};
use nalgebra::{SVector, Vector2, Vector3};
use std::any::Any;
use std::collections::{BTreeMap, HashMap};

/// A variable's key: a letter naming its kind and an index, as GTSAM's
/// `Symbol('x', 3)`; displayed (and debug-printed) as `x3`.
///
/// Keys order poses (`x`) first, then landmarks (`l`), then the other
/// letters in alphabetical order, and by index within a letter, so that
/// maps over keys list a pose graph's variables as maps over [`VarId`] do.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Key {
    /// The letter.
    pub tag: char,
    /// The index.
    pub index: u64,
}

/// The letter of pose keys.
const POSE: char = 'x';
/// The letter of landmark keys.
const LANDMARK: char = 'l';

impl Key {
    /// The key `tag` `index`.
    pub const fn new(tag: char, index: u64) -> Self {
        Self { tag, index }
    }
    /// The pose-graph identity of a pose (`x`) or landmark (`l`) key.
    pub fn var_id(self) -> Option<VarId> {
        match self.tag {
            POSE => Some(VarId::Pose(self.index)),
            LANDMARK => Some(VarId::Landmark(self.index)),
            _ => None,
        }
    }
    /// Whether this is a pose key (`x`).
    pub fn is_pose(self) -> bool {
        self.tag == POSE
    }
    /// The rank of the letter in the key order.
    fn rank(self) -> (u8, char) {
        match self.tag {
            POSE => (0, self.tag),
            LANDMARK => (1, self.tag),
            _ => (2, self.tag),
        }
    }
}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.rank(), self.index).cmp(&(other.rank(), other.index))
    }
}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl From<VarId> for Key {
    fn from(v: VarId) -> Self {
        match v {
            VarId::Pose(i) => X(i),
            VarId::Landmark(j) => L(j),
        }
    }
}

impl std::fmt::Display for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}{}", self.tag, self.index)
    }
}

/// Serialised as its display form, `"x3"`.
impl serde::Serialize for Key {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for Key {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        let mut chars = text.chars();
        let tag = chars
            .next()
            .ok_or_else(|| serde::de::Error::custom("an empty key"))?;
        let index = chars.as_str().parse().map_err(|_| {
            serde::de::Error::custom(format!("key {text:?} is not a letter and an index"))
        })?;
        Ok(Self { tag, index })
    }
}

impl std::fmt::Debug for Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{self}")
    }
}

/// The key of robot pose `i`: `x<i>`.
#[allow(non_snake_case)]
pub const fn X(i: u64) -> Key {
    Key::new(POSE, i)
}

/// The key of landmark `j`: `l<j>`.
#[allow(non_snake_case)]
pub const fn L(j: u64) -> Key {
    Key::new(LANDMARK, j)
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
    /// The value as the data enum [`Value`], for the built-in types; user
    /// types keep the default, `None`.
    fn to_value(&self) -> Option<Value> {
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
    fn to_value(&self) -> Option<Value> {
        Some(Value::Pose2(*self))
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
    fn to_value(&self) -> Option<Value> {
        Some(Value::Pose3(*self))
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
    fn to_value(&self) -> Option<Value> {
        Some(Value::Point2(*self))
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
    fn to_value(&self) -> Option<Value> {
        Some(Value::Point3(*self))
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

/// A stored value: a built-in one as the [`Value`] enum (no allocation,
/// no virtual call), any other behind [`AnyVariable`].
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Stored {
    /// A built-in value.
    Builtin(Value),
    /// A user variable.
    User(Box<dyn AnyVariable>),
}

impl Stored {
    /// The stored form of `value`.
    pub(crate) fn of<V: Variable<D>, const D: usize>(value: V) -> Self {
        match value.to_value() {
            Some(v) => Self::Builtin(v),
            None => Self::User(Box::new(Erased::<V, D>(value))),
        }
    }
    /// Tangent dimension.
    pub(crate) fn dim(&self) -> usize {
        match self {
            Self::Builtin(Value::Pose2(_)) => 3,
            Self::Builtin(Value::Pose3(_)) => 6,
            Self::Builtin(Value::Point2(_)) => 2,
            Self::Builtin(Value::Point3(_)) => 3,
            Self::User(u) => u.dim(),
        }
    }
    /// Whether every number is finite.
    pub(crate) fn all_finite(&self) -> bool {
        match self {
            Self::Builtin(Value::Pose2(p)) => p.all_finite(),
            Self::Builtin(Value::Pose3(p)) => p.all_finite(),
            Self::Builtin(Value::Point2(p)) => p.all_finite(),
            Self::Builtin(Value::Point3(p)) => p.all_finite(),
            Self::User(u) => u.all_finite(),
        }
    }
    /// The typed view, if this holds a `V`.
    pub(crate) fn typed<const D: usize, V: Variable<D>>(&self) -> Option<&V> {
        match self {
            Self::Builtin(v) => V::from_value(v),
            Self::User(u) => u.as_any().downcast_ref::<V>(),
        }
    }
    /// The built-in value, if this is one.
    pub(crate) fn builtin(&self) -> Option<&Value> {
        match self {
            Self::Builtin(v) => Some(v),
            Self::User(_) => None,
        }
    }
    /// Whether both hold the same type.
    pub(crate) fn same_type(&self, other: &Stored) -> bool {
        match (self, other) {
            (Self::Builtin(a), Self::Builtin(b)) => {
                std::mem::discriminant(a) == std::mem::discriminant(b)
            }
            (Self::User(a), Self::User(b)) => a.as_any().type_id() == b.as_any().type_id(),
            _ => false,
        }
    }
    /// `self = self (+) delta`; `delta.len()` is [`Stored::dim`].
    pub(crate) fn retract(&mut self, delta: &[f64]) {
        match self {
            Self::Builtin(Value::Pose2(p)) => {
                *p = p.retract(&SVector::<f64, 3>::from_column_slice(delta))
            }
            Self::Builtin(Value::Pose3(p)) => {
                *p = p.retract(&SVector::<f64, 6>::from_column_slice(delta))
            }
            Self::Builtin(Value::Point2(p)) => *p += Vector2::from_column_slice(delta),
            Self::Builtin(Value::Point3(p)) => *p += Vector3::from_column_slice(delta),
            Self::User(u) => u.oplus_in_place(delta),
        }
    }
    /// `self (+) delta`.
    pub(crate) fn retracted(&self, delta: &[f64]) -> Self {
        let mut out = self.clone();
        out.retract(delta);
        out
    }
}

/// The values of all variables, addressed by [`Key`] or by slot (the
/// insertion order); see the [module documentation](self).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Values {
    keys: Vec<Key>,
    stored: Vec<Stored>,
    slots: HashMap<Key, usize>,
}

impl Values {
    /// An empty store.
    pub fn new() -> Self {
        Self::default()
    }
    /// Inserts or replaces the value of `key`, of any [`Variable`] type
    /// (the built-in `Se2`, `Se3`, `Vector2<f64>`, `Vector3<f64>`, or a
    /// user type). Fails with [`SmootherError::NonFiniteValue`], leaving
    /// the store unchanged, if a number of `value` is NaN or infinite.
    ///
    /// ```
    /// use diptych_smoother::{L, Values, X};
    /// use diptych_geometry::{LieGroup, Se2};
    /// use nalgebra::Vector2;
    ///
    /// let mut values = Values::new();
    /// values.insert(X(0), Se2::identity())?;
    /// values.insert(L(4), Vector2::new(3.0, -1.0))?;
    /// assert_eq!(values.len(), 2);
    /// assert_eq!(values.get::<Vector2<f64>, 2>(L(4)), Some(&Vector2::new(3.0, -1.0)));
    /// # Ok::<(), diptych_smoother::SmootherError>(())
    /// ```
    pub fn insert<V: Variable<D>, const D: usize>(
        &mut self,
        key: impl Into<Key>,
        value: V,
    ) -> Result<(), SmootherError> {
        const { assert!(D > 0, "a variable needs a tangent dimension of at least 1") };
        let key = key.into();
        if !value.all_finite() {
            return Err(SmootherError::NonFiniteValue { var: key });
        }
        self.put(key, Stored::of::<V, D>(value));
        Ok(())
    }
    /// The value of `key` as a `V`, or `None` if `key` has no value or a
    /// value of another type.
    pub fn get<V: Variable<D>, const D: usize>(&self, key: impl Into<Key>) -> Option<&V> {
        self.slot(key).and_then(|s| self.stored[s].typed::<D, V>())
    }
    /// The value of `key` as the data enum [`Value`], if it has a built-in
    /// type (e.g. to write it to a [`diptych_core::PoseGraph`]).
    pub fn value(&self, key: impl Into<Key>) -> Option<Value> {
        self.slot(key)
            .and_then(|s| self.stored[s].builtin().copied())
    }
    /// The slot of `key`.
    pub fn slot(&self, key: impl Into<Key>) -> Option<usize> {
        self.slots.get(&key.into()).copied()
    }
    /// Whether `key` has a value.
    pub fn contains(&self, key: impl Into<Key>) -> bool {
        self.slot(key).is_some()
    }
    /// The key in `slot`; `None` past the end.
    pub fn key_at(&self, slot: usize) -> Option<Key> {
        self.keys.get(slot).copied()
    }
    /// The tangent dimension of the variable in `slot`; `None` past the end.
    pub fn dim_at(&self, slot: usize) -> Option<usize> {
        self.stored.get(slot).map(Stored::dim)
    }
    /// Number of variables.
    pub fn len(&self) -> usize {
        self.keys.len()
    }
    /// Whether the store is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Every key, in slot order.
    pub fn keys(&self) -> impl Iterator<Item = Key> + '_ {
        self.keys.iter().copied()
    }
    /// The variables a pose graph can hold (a pose or landmark key with a
    /// built-in value) as an ordered map, e.g. to write a
    /// [`diptych_core::PoseGraph`].
    pub fn to_map(&self) -> BTreeMap<VarId, Value> {
        self.keys
            .iter()
            .zip(&self.stored)
            .filter_map(|(k, s)| Some((k.var_id()?, *s.builtin()?)))
            .collect()
    }
    /// What `slot` holds; `slot` must be below [`Values::len`].
    pub(crate) fn stored(&self, slot: usize) -> &Stored {
        &self.stored[slot]
    }
    /// Replaces what `slot` holds.
    pub(crate) fn set_stored(&mut self, slot: usize, value: Stored) {
        self.stored[slot] = value;
    }
    /// Retracts the value in `slot` by `delta`.
    pub(crate) fn retract_at(&mut self, slot: usize, delta: &[f64]) {
        self.stored[slot].retract(delta);
    }
    /// Inserts or replaces the value of `key` without checks.
    pub(crate) fn put(&mut self, key: Key, value: Stored) {
        match self.slots.get(&key) {
            Some(&slot) => self.stored[slot] = value,
            None => {
                self.slots.insert(key, self.keys.len());
                self.keys.push(key);
                self.stored.push(value);
            }
        }
    }
}

/// Values from data, e.g. a pose graph's `(VarId, Value)` pairs. Finiteness
/// is checked by the problem or the iSAM2 update that takes them.
impl<K: Into<Key>> FromIterator<(K, Value)> for Values {
    fn from_iter<T: IntoIterator<Item = (K, Value)>>(iter: T) -> Self {
        let mut values = Values::new();
        values.extend(iter);
        values
    }
}

/// Inserts or replaces values from data, as [`Values::from_iter`].
impl<K: Into<Key>> Extend<(K, Value)> for Values {
    fn extend<T: IntoIterator<Item = (K, Value)>>(&mut self, iter: T) {
        for (k, v) in iter {
            self.put(k.into(), Stored::Builtin(v));
        }
    }
}
