//! Assembles a [`PoseGraph`] line by line and checks it as a whole: unique
//! vertex ids, factors that refer to defined vertices of the right type,
//! one id space where the format has one, and an initial guess for
//! variables that the file gives no value.

use crate::error::{DatasetError, ParseError};
use crate::format::Warning;
use crate::lines::{Line, information_error, is_information, repair_information};
use diptych_core::graph::{Factor, FactorKind, PoseGraph, Value, VarId};
use diptych_core::graph_ops::initialise_by_chaining;
use nalgebra::SMatrix;
use std::collections::HashMap;
use std::path::Path;

/// Whether poses and landmarks share the file's id numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum IdSpace {
    /// One id space (g2o, TORO): a pose and a landmark may not share an id.
    Shared,
    /// Separate id spaces (iSAM): pose 3 and landmark 3 are different.
    Separate,
}

/// The type of a variable's value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ValueType {
    Pose2,
    Pose3,
    Point2,
    Point3,
}

impl ValueType {
    pub(crate) fn of(value: &Value) -> Self {
        match value {
            Value::Pose2(_) => Self::Pose2,
            Value::Pose3(_) => Self::Pose3,
            Value::Point2(_) => Self::Point2,
            Value::Point3(_) => Self::Point3,
        }
    }

    fn describe(self) -> &'static str {
        match self {
            Self::Pose2 => "a 2D pose",
            Self::Pose3 => "a 3D pose",
            Self::Point2 => "a 2D landmark",
            Self::Point3 => "a 3D landmark",
        }
    }
}

/// Where a factor refers to a variable, and as what.
struct Reference {
    var: VarId,
    expected: ValueType,
    line: usize,
    column: usize,
}

/// Incremental graph construction for one file.
pub(crate) struct Builder<'a> {
    file: &'a Path,
    id_space: IdSpace,
    graph: PoseGraph,
    defined_at: HashMap<VarId, usize>,
    pose_vertices: bool,
    landmark_vertices: bool,
    references: Vec<Reference>,
    fixes: Vec<(u64, usize, usize)>,
    warnings: Vec<Warning>,
    repair_information: bool,
    repaired: usize,
}

fn raw(var: VarId) -> u64 {
    match var {
        VarId::Pose(i) | VarId::Landmark(i) => i,
    }
}

fn other_kind(var: VarId) -> VarId {
    match var {
        VarId::Pose(i) => VarId::Landmark(i),
        VarId::Landmark(i) => VarId::Pose(i),
    }
}

fn describe(var: VarId) -> String {
    match var {
        VarId::Pose(i) => format!("pose {i}"),
        VarId::Landmark(i) => format!("landmark {i}"),
    }
}

impl<'a> Builder<'a> {
    pub(crate) fn new(file: &'a Path, id_space: IdSpace) -> Self {
        Self {
            file,
            id_space,
            graph: PoseGraph::default(),
            defined_at: HashMap::new(),
            pose_vertices: false,
            landmark_vertices: false,
            references: Vec::new(),
            fixes: Vec::new(),
            warnings: Vec::new(),
            repair_information: false,
            repaired: 0,
        }
    }

    /// Repairs information matrices that are not positive definite instead
    /// of refusing them (see [`Builder::information`]).
    pub(crate) fn repairing_information(mut self, repair: bool) -> Self {
        self.repair_information = repair;
        self
    }

    /// Checks an information matrix read at `column` of `line`. One that
    /// is not positive definite is an error, unless repairing is on: then it
    /// is replaced by [`repair_information`]'s matrix, with a warning on
    /// the line (and a count of the repairs when the file is finished).
    pub(crate) fn information<const N: usize>(
        &mut self,
        line: &Line<'_>,
        column: usize,
        m: SMatrix<f64, N, N>,
    ) -> Result<SMatrix<f64, N, N>, ParseError> {
        if is_information(&m) {
            return Ok(m);
        }
        if !self.repair_information {
            return Err(information_error(line, column, &m));
        }
        let Some((repaired, repair)) = repair_information(&m) else {
            return Err(line.error(
                column,
                "an information matrix with a positive eigenvalue (to repair)",
                "a matrix with none, or a non-finite entry",
            ));
        };
        self.repaired += 1;
        self.warn(
            Some(line.line_number()),
            format!(
                "column {column}: information matrix not positive definite (smallest \
                 eigenvalue {:e}); {} eigenvalue(s) raised to {:e}",
                repair.smallest, repair.clipped, repair.floor
            ),
        );
        Ok(repaired)
    }

    /// Records a warning about `line` (or the whole file).
    pub(crate) fn warn(&mut self, line: Option<usize>, message: impl Into<String>) {
        self.warnings.push(Warning {
            file: self.file.to_path_buf(),
            line,
            message: message.into(),
        });
    }

    /// Adds a vertex line's value; `id_column` is where its id is written.
    pub(crate) fn vertex(
        &mut self,
        line: &Line<'_>,
        id_column: usize,
        var: VarId,
        value: Value,
    ) -> Result<(), ParseError> {
        if let Some(previous) = self.defined_at.get(&var) {
            return Err(line.error(
                id_column,
                "a vertex id not defined before",
                format!("{} already defined on line {previous}", describe(var)),
            ));
        }
        if self.id_space == IdSpace::Shared
            && let Some(previous) = self.defined_at.get(&other_kind(var))
        {
            return Err(line.error(
                id_column,
                "an id not used by another vertex",
                format!(
                    "id {} already used by a vertex on line {previous}",
                    raw(var)
                ),
            ));
        }
        match var {
            VarId::Pose(_) => self.pose_vertices = true,
            VarId::Landmark(_) => self.landmark_vertices = true,
        }
        self.defined_at.insert(var, line.line_number());
        self.graph.values.insert(var, value);
        Ok(())
    }

    /// Adds a factor read from `line`; `refs` are its variables with the
    /// value type each must have and the column of each id.
    pub(crate) fn factor(
        &mut self,
        line: &Line<'_>,
        kind: FactorKind,
        refs: &[(VarId, ValueType, usize)],
    ) {
        for &(var, expected, column) in refs {
            self.references.push(Reference {
                var,
                expected,
                line: line.line_number(),
                column,
            });
        }
        self.graph.factors.push(Factor {
            kind,
            line: Some(line.line_number()),
        });
    }

    /// A line whose tag the format does not know: an error, or, when
    /// `lenient`, a warning and the line is skipped.
    pub(crate) fn unknown_tag(
        &mut self,
        line: &Line<'_>,
        lenient: bool,
        expected: &str,
    ) -> Result<(), ParseError> {
        if lenient {
            self.warn(
                Some(line.line_number()),
                format!("skipped unknown tag `{}`", line.tag()),
            );
            Ok(())
        } else {
            Err(line.error(line.column_of(line.tag()), expected, line.tag()))
        }
    }

    /// Records a g2o `FIX` of the vertex with file id `id`.
    pub(crate) fn fix(&mut self, line: &Line<'_>, id: u64, column: usize) {
        self.fixes.push((id, line.line_number(), column));
    }

    fn error(&self, line: usize, column: usize, expected: &str, found: String) -> ParseError {
        ParseError {
            file: self.file.to_path_buf(),
            line,
            column,
            expected: expected.to_string(),
            found,
        }
    }

    /// Checks every reference against the vertices and the id space.
    fn check_references(&self) -> Result<(), ParseError> {
        // Variables first met in a factor (no vertex line): type and line.
        let mut seen: HashMap<VarId, (ValueType, usize)> = HashMap::new();
        for r in &self.references {
            let found = match self.graph.values.get(&r.var) {
                Some(value) => Some((
                    ValueType::of(value),
                    self.defined_at.get(&r.var).copied().unwrap_or(0),
                )),
                None => {
                    let has_vertices = match r.var {
                        VarId::Pose(_) => self.pose_vertices,
                        VarId::Landmark(_) => self.landmark_vertices,
                    };
                    if has_vertices {
                        return Err(self.error(
                            r.line,
                            r.column,
                            "the id of a vertex defined in the file",
                            format!("{}, which has no vertex line", describe(r.var)),
                        ));
                    }
                    self.check_id_space(r, &seen)?;
                    seen.get(&r.var).copied()
                }
            };
            match found {
                Some((kind, line)) if kind != r.expected => {
                    return Err(self.error(
                        r.line,
                        r.column,
                        &format!("the id of {}", r.expected.describe()),
                        format!("{}, {} on line {line}", describe(r.var), kind.describe()),
                    ));
                }
                Some(_) => {}
                None => {
                    seen.insert(r.var, (r.expected, r.line));
                }
            }
        }
        Ok(())
    }

    /// In a shared id space, a variable without a vertex line may not
    /// reuse the id of a variable of the other kind. (Variables with vertex
    /// lines were checked by [`Builder::vertex`].)
    fn check_id_space(
        &self,
        r: &Reference,
        seen: &HashMap<VarId, (ValueType, usize)>,
    ) -> Result<(), ParseError> {
        if self.id_space == IdSpace::Separate {
            return Ok(());
        }
        let other = other_kind(r.var);
        let line = match self.graph.values.get(&other) {
            Some(_) => self.defined_at.get(&other).copied(),
            None => seen.get(&other).map(|(_, line)| *line),
        };
        match line {
            Some(line) => Err(self.error(
                r.line,
                r.column,
                &format!("{} id", r.expected.describe()),
                format!(
                    "id {} used on line {line} for another kind of variable",
                    raw(r.var)
                ),
            )),
            None => Ok(()),
        }
    }

    /// Resolves `FIX` ids to the variables they name.
    fn resolve_fixes(&mut self) -> Result<(), ParseError> {
        for &(id, line, column) in &self.fixes {
            let pose = VarId::Pose(id);
            let landmark = VarId::Landmark(id);
            let referenced = |v: VarId| self.references.iter().any(|r| r.var == v);
            let var = if self.graph.values.contains_key(&pose) || referenced(pose) {
                pose
            } else if self.graph.values.contains_key(&landmark) || referenced(landmark) {
                landmark
            } else {
                return Err(self.error(
                    line,
                    column,
                    "the id of a vertex",
                    format!("id {id}, which is not in the graph"),
                ));
            };
            self.graph.fixed.insert(var);
        }
        Ok(())
    }

    /// Checks the whole graph and fills in missing initial values.
    pub(crate) fn finish(mut self) -> Result<(PoseGraph, Vec<Warning>), DatasetError> {
        if self.graph.values.is_empty() && self.graph.factors.is_empty() {
            return Err(DatasetError::Empty {
                file: self.file.to_path_buf(),
            });
        }
        self.check_references()?;
        self.resolve_fixes()?;
        // Where a kind has vertex lines, check_references made sure every
        // reference to it has a value.
        let missing = self.references.iter().any(|r| match r.var {
            VarId::Pose(_) => !self.pose_vertices,
            VarId::Landmark(_) => !self.landmark_vertices,
        });
        if missing {
            let report = initialise_by_chaining(&mut self.graph);
            if report.components > 1 {
                self.warn(
                    None,
                    format!(
                        "the poses without initial values form {} disconnected components; \
                         each was initialised from its lowest pose id at the origin",
                        report.components
                    ),
                );
            }
            if !report.uninitialised.is_empty() {
                self.warn(
                    None,
                    format!(
                        "{} variables could not be initialised from the measurements",
                        report.uninitialised.len()
                    ),
                );
            }
        }
        if self.repaired > 0 {
            self.warn(
                None,
                format!(
                    "{} information matrices were not positive definite and were repaired",
                    self.repaired
                ),
            );
        }
        Ok((self.graph, self.warnings))
    }
}
