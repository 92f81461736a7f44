//! The Bayes tree: cliques with dense conditionals, removal of the top,
//! re-elimination into new cliques, and wildfire back-substitution.
//!
//! A clique holds its frontal variables `F` (in elimination order) and its
//! separator `S` (variables of its ancestors), and the Gaussian conditional
//! `p(x_F | x_S)` as `R x_F + S x_S = d` with `R` upper triangular, stored
//! as the first `|F|` columns of the Cholesky-eliminated clique matrix:
//! `L_FF = R^T` above `L_SF = S^T`. Each non-root clique also keeps the
//! marginal it passed to its parent, which is reused when its parent is
//! re-eliminated and the clique is an orphan: with
//! [`Factorization::Cholesky`] the marginal information (the Schur
//! complement on `S`), with [`Factorization::Qr`] its square root
//! `R_m x_S = d_m` (the rows of the triangular factor below the
//! conditional). Both live in the clique's `(|F| + |S|)`-square matrix:
//! the conditional in its first `|F|` columns, the marginal in its
//! trailing `|S| x |S|` block. A Cholesky clique matrix is assembled and
//! eliminated in the storage it keeps (the storage of removed cliques is
//! reused), so nothing is copied out. A QR clique
//! stacks the whitened Jacobian rows of its factors and the square-root
//! marginals of its children and triangularises them with Householder QR;
//! its conditional is stored in the same transposed form, so that
//! back-substitution and covariance recovery do not depend on the
//! factorisation.

use super::Factorization;
use super::dense::{
    REGULARIZING_INFORMATION, RELATIVE_PIVOT_TOLERANCE, dot, partial_cholesky,
    solve_upper_transposed,
};
use super::linear_factor::{LinearFactor, LinearForm};
use super::ordering::constrained_min_degree;
use nalgebra::{DMatrix, DMatrixView, DVector, DVectorView};
use std::collections::BTreeMap;

/// A clique of the tree: its index in the tree's clique storage. The id
/// of a removed clique is given to a clique built later, so an id names
/// the same clique only as long as [`BayesTree::is_live`] holds and its
/// [`Clique::generation`] is unchanged.
///
/// A variable without a clique is `None` in an `Option<CliqueId>` rather
/// than a sentinel id, as the check is off the hot paths: a variable's
/// clique is read once per variable or once per clique on a path to a
/// root, never in the dense elimination loops (and the `Option` first rows
/// of a clique's variables once per variable block).
///
/// Variables are named by their slot (a bare `usize`, the index of the
/// engine's per-variable arrays, as everywhere in iSAM2); the indices local
/// to one elimination (a variable's place among the top's variables, a
/// symbolic clique) stay inside [`BayesTree::eliminate_top`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct CliqueId(usize);

impl std::fmt::Display for CliqueId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

/// One clique of the tree.
#[derive(Clone, Debug)]
pub(crate) struct Clique {
    /// Frontal variables in elimination order.
    pub frontals: Vec<usize>,
    /// Separator variables in elimination order.
    pub separator: Vec<usize>,
    /// Scalar dimension of the frontal variables.
    pub frontal_dim: usize,
    /// The eliminated clique matrix, `(|F| + |S|)`-square, column-major.
    /// Its first `|F|` columns are the conditional `[L_FF; L_SF]`, `L_FF`
    /// lower triangular; its trailing `|S| x |S|` block is the marginal on
    /// the separator passed to the parent (empty for a root). Cholesky: the
    /// marginal information, of which only the lower triangle is
    /// meaningful. QR: the upper-triangular square root `R_m` of the
    /// marginal information (zero below the diagonal). The strict upper
    /// triangle of `L_FF` and the block right of the conditional above the
    /// marginal hold stale numbers and are never read.
    pub matrix: DMatrix<f64>,
    /// The eliminated right-hand side: `d` of the conditional in the first
    /// `|F|` entries; after them the marginal information vector
    /// (Cholesky) or the right-hand side `d_m` of `R_m x_S = d_m` (QR).
    pub rhs: DVector<f64>,
    /// Parent clique.
    pub parent: Option<CliqueId>,
    /// Child cliques.
    pub children: Vec<CliqueId>,
    /// The update that built this clique.
    pub generation: u64,
}

impl Clique {
    /// The marginal passed to the parent, `|S| x |S|` (see
    /// [`Clique::matrix`]).
    pub fn marginal(&self) -> DMatrixView<'_, f64> {
        let fd = self.frontal_dim;
        let sd = self.matrix.nrows() - fd;
        self.matrix.view((fd, fd), (sd, sd))
    }
}

/// The cliques, the roots and the clique of every variable.
#[derive(Clone, Debug, Default)]
pub(crate) struct BayesTree {
    /// The cliques by [`CliqueId`]; `None` for a removed clique whose id is
    /// in `free`.
    cliques: Vec<Option<Clique>>,
    free: Vec<CliqueId>,
    /// Root cliques (one per connected part).
    roots: Vec<CliqueId>,
    /// Clique whose frontal variables include each variable (by slot), if
    /// the variable is in the tree.
    var_clique: Vec<Option<CliqueId>>,
    /// Scratch by slot: a variable's index among the top's variables,
    /// `None` outside [`BayesTree::eliminate_top`].
    local: Vec<Option<usize>>,
    /// Scratch by slot: a variable's first row and column in the clique
    /// matrix being built, `None` outside [`eliminate_clique`].
    first_rows: Vec<Option<usize>>,
    /// Storage of the clique matrices removed by the current update, by
    /// capacity, reused for the cliques it builds.
    buffers: Buffers,
    /// Number of live cliques.
    live: usize,
}

/// What the elimination of the top reports.
pub(crate) struct Eliminated {
    /// Cliques built.
    pub cliques: usize,
    /// Variables (indices) whose pivot was regularised.
    pub regularized: Vec<usize>,
}

/// The factors and orphans that the top of the tree is rebuilt from.
pub(crate) struct TopProblem<'a> {
    /// Variables to eliminate.
    pub vars: Vec<usize>,
    /// Linearised factors whose variables are all in `vars`.
    pub factors: Vec<&'a LinearFactor>,
    /// Orphaned subtrees, whose separators are in `vars`.
    pub orphans: Vec<CliqueId>,
}

/// One source of information in the re-elimination.
#[derive(Clone, Copy)]
enum Item {
    Factor(usize),
    Orphan(CliqueId),
}

/// The symbolic elimination of the top: the information sources, those
/// assigned to each local variable, the cliques and the clique of each
/// local variable. A local variable is an index into the top's variables;
/// a symbolic clique is an index into `symbolic` (children after their
/// parent), which becomes a [`CliqueId`] when the clique is built.
#[derive(Clone, Copy)]
struct Structure<'a> {
    items: &'a [Item],
    assigned: &'a [Vec<usize>],
    symbolic: &'a [SymbolicClique],
    clique_of: &'a [usize],
}

/// The clique structure computed before the numbers.
struct SymbolicClique {
    frontals: Vec<usize>,
    separator: Vec<usize>,
    parent: Option<usize>,
}

impl BayesTree {
    /// Registers variables up to index `n - 1`.
    pub fn grow(&mut self, n: usize) {
        self.var_clique.resize(n, None);
        self.local.resize(n, None);
        self.first_rows.resize(n, None);
    }

    /// Number of live cliques.
    pub fn len(&self) -> usize {
        self.live
    }

    /// Whether `id` names a clique of the tree.
    pub fn is_live(&self, id: CliqueId) -> bool {
        self.cliques.get(id.0).is_some_and(Option::is_some)
    }

    /// The clique `id`.
    pub fn clique(&self, id: CliqueId) -> &Clique {
        self.cliques[id.0]
            .as_ref()
            .unwrap_or_else(|| unreachable!("clique {id} is live"))
    }

    /// The clique whose frontal variables include variable `v` (a slot),
    /// `None` if `v` is not in the tree.
    pub fn clique_of(&self, v: usize) -> Option<CliqueId> {
        self.var_clique.get(v).copied().flatten()
    }

    fn allocate(&mut self) -> CliqueId {
        self.live += 1;
        match self.free.pop() {
            Some(id) => id,
            None => {
                self.cliques.push(None);
                CliqueId(self.cliques.len() - 1)
            }
        }
    }

    /// Removes every clique on the path from the cliques of `affected` to
    /// their roots. Returns the frontal variables of the removed cliques and
    /// the orphans (children of removed cliques that remain, now detached).
    pub fn remove_top(&mut self, affected: &[usize]) -> (Vec<usize>, Vec<CliqueId>) {
        let mut removed = Vec::new();
        for &v in affected {
            let mut next = self.var_clique[v];
            while let Some(c) = next {
                let Some(clique) = self.cliques[c.0].take() else {
                    break;
                };
                next = clique.parent;
                removed.push((c, clique));
            }
        }
        let mut top_vars = Vec::new();
        let mut orphans = Vec::new();
        for (id, clique) in &removed {
            for &v in &clique.frontals {
                self.var_clique[v] = None;
                top_vars.push(v);
            }
            for &child in &clique.children {
                if let Some(orphan) = self.cliques[child.0].as_mut() {
                    orphan.parent = None;
                    orphans.push(child);
                }
            }
            self.free.push(*id);
            self.live -= 1;
        }
        for (_, clique) in removed {
            self.buffers.give(clique.matrix.data.into());
        }
        self.roots.retain(|r| self.cliques[r.0].is_some());
        (top_vars, orphans)
    }

    /// Eliminates `top` into new cliques (ordered by constrained minimum
    /// degree, `last[v]` marking the variables to eliminate last) and
    /// re-attaches its orphans. `dims` gives each variable's tangent
    /// dimension; the factors and the orphans' marginals are in the form
    /// of `factorization`, which is also the one every clique is built with.
    pub fn eliminate_top(
        &mut self,
        top: &TopProblem<'_>,
        dims: &[usize],
        last: &[bool],
        factorization: Factorization,
        generation: u64,
    ) -> Eliminated {
        let m = top.vars.len();
        for (l, &v) in top.vars.iter().enumerate() {
            self.local[v] = Some(l);
        }
        let local = |local: &[Option<usize>], v: usize| {
            local[v].unwrap_or_else(|| unreachable!("variable {v} is in the top"))
        };
        let mut items = Vec::with_capacity(top.factors.len() + top.orphans.len());
        let mut starts = Vec::with_capacity(items.capacity() + 1);
        let mut flat = Vec::new();
        starts.push(0);
        for (i, f) in top.factors.iter().enumerate() {
            items.push(Item::Factor(i));
            flat.extend(f.vars.iter().map(|&v| local(&self.local, v)));
            starts.push(flat.len());
        }
        for &o in &top.orphans {
            items.push(Item::Orphan(o));
            let separator = &self.clique(o).separator;
            flat.extend(separator.iter().map(|&v| local(&self.local, v)));
            starts.push(flat.len());
        }
        for &v in &top.vars {
            self.local[v] = None;
        }
        let item_vars: Vec<&[usize]> = starts.windows(2).map(|w| &flat[w[0]..w[1]]).collect();
        let last_local: Vec<bool> = top.vars.iter().map(|&v| last[v]).collect();
        let order = constrained_min_degree(m, &item_vars, &last_local);
        let mut position = vec![0; m];
        for (p, &l) in order.iter().enumerate() {
            position[l] = p;
        }
        let mut assigned: Vec<Vec<usize>> = vec![Vec::new(); m];
        for (i, vars) in item_vars.iter().enumerate() {
            if let Some(&first) = vars.iter().min_by_key(|&&l| position[l]) {
                assigned[first].push(i);
            }
        }
        let separators = symbolic_separators(&order, &position, &assigned, &item_vars);
        let (symbolic, clique_of) = build_cliques(&order, &separators);
        let structure = Structure {
            items: &items,
            assigned: &assigned,
            symbolic: &symbolic,
            clique_of: &clique_of,
        };
        self.numeric(top, dims, &structure, factorization, generation)
    }

    fn numeric(
        &mut self,
        top: &TopProblem<'_>,
        dims: &[usize],
        structure: &Structure<'_>,
        factorization: Factorization,
        generation: u64,
    ) -> Eliminated {
        let Structure {
            items,
            assigned,
            symbolic,
            clique_of,
        } = *structure;
        let ids: Vec<CliqueId> = symbolic.iter().map(|_| self.allocate()).collect();
        let mut children: Vec<Vec<CliqueId>> = vec![Vec::new(); symbolic.len()];
        for (s, sc) in symbolic.iter().enumerate() {
            if let Some(p) = sc.parent {
                children[p].push(ids[s]);
            }
        }
        for (l, list) in assigned.iter().enumerate() {
            for &i in list {
                if let Item::Orphan(o) = items[i] {
                    children[clique_of[l]].push(o);
                    if let Some(orphan) = self.cliques[o.0].as_mut() {
                        orphan.parent = Some(ids[clique_of[l]]);
                    }
                }
            }
        }
        let mut first_rows = std::mem::take(&mut self.first_rows);
        let mut buffers = std::mem::take(&mut self.buffers);
        let mut regularized = Vec::new();
        for s in (0..symbolic.len()).rev() {
            let sc = &symbolic[s];
            let frontals: Vec<usize> = sc.frontals.iter().map(|&l| top.vars[l]).collect();
            let separator: Vec<usize> = sc.separator.iter().map(|&l| top.vars[l]).collect();
            let sources: Vec<Source<'_>> = sc
                .frontals
                .iter()
                .flat_map(|&l| assigned[l].iter())
                .filter_map(|&i| match items[i] {
                    Item::Factor(f) => Some(Source::Factor(top.factors[f])),
                    Item::Orphan(_) => None,
                })
                .chain(
                    children[s]
                        .iter()
                        .filter_map(|&c| self.cliques[c.0].as_ref())
                        .map(Source::Marginal),
                )
                .collect();
            let (mut clique, reg) = eliminate_clique(
                frontals,
                separator,
                &sources,
                dims,
                factorization,
                &mut first_rows,
                &mut buffers,
            );
            regularized.extend(reg);
            clique.parent = sc.parent.map(|p| ids[p]);
            clique.children = std::mem::take(&mut children[s]);
            clique.generation = generation;
            for &v in &clique.frontals {
                self.var_clique[v] = Some(ids[s]);
            }
            if clique.parent.is_none() {
                self.roots.push(ids[s]);
            }
            self.cliques[ids[s].0] = Some(clique);
        }
        self.first_rows = first_rows;
        buffers.clear();
        self.buffers = buffers;
        Eliminated {
            cliques: symbolic.len(),
            regularized,
        }
    }

    /// Back-substitution from the roots into `delta` (`offsets[v]` is the
    /// first entry of variable `v`, `offsets[n]` the total), by GTSAM's
    /// wildfire rule (`optimizeWildfireNode`). A clique is replaced if
    /// `full` or if it was built after generation `since` (the last one
    /// whose cliques `delta` accounts for). It is solved if it is replaced
    /// or one of its separator variables is marked changed; then its
    /// frontal variables are marked changed and take their new `delta` if
    /// it is replaced or one of them moved by at least `wildfire` (infinity
    /// norm; with `wildfire` 0, by anything at all), and otherwise keep
    /// their previous `delta`. Only the children of a solved clique are
    /// visited. Pushes onto `moved` every variable whose `delta` changed.
    /// Returns the number of variables solved.
    pub fn back_substitute(
        &self,
        delta: &mut [f64],
        offsets: &[usize],
        since: u64,
        wildfire: f64,
        full: bool,
        moved: &mut Vec<usize>,
    ) -> usize {
        let mut solved = 0;
        let mut changed = vec![false; offsets.len() - 1];
        let mut stack: Vec<CliqueId> = self.roots.clone();
        let mut rhs = Vec::new();
        let mut separator_delta = Vec::new();
        while let Some(c) = stack.pop() {
            let clique = self.clique(c);
            let replaced = full || clique.generation > since;
            if !replaced && !clique.separator.iter().any(|&v| changed[v]) {
                continue;
            }
            solve_clique(clique, delta, offsets, &mut rhs, &mut separator_delta);
            solved += clique.frontals.len();
            stack.extend(clique.children.iter().copied());
            let mut largest = 0.0f64;
            let mut k = 0;
            for &v in &clique.frontals {
                let (o, len) = (offsets[v], offsets[v + 1] - offsets[v]);
                largest = rhs[k..k + len]
                    .iter()
                    .zip(&delta[o..o + len])
                    .fold(largest, |m, (new, old)| m.max((new - old).abs()));
                k += len;
            }
            if !(replaced || (largest >= wildfire && largest > 0.0)) {
                continue;
            }
            let mut k = 0;
            for &v in &clique.frontals {
                let (o, len) = (offsets[v], offsets[v + 1] - offsets[v]);
                changed[v] = true;
                if rhs[k..k + len] != delta[o..o + len] {
                    moved.push(v);
                    delta[o..o + len].copy_from_slice(&rhs[k..k + len]);
                }
                k += len;
            }
        }
        solved
    }
}

/// Solves a clique's conditional for its frontal `delta` (into `out`) given
/// the separator's current `delta` (gathered into `separator_delta`).
fn solve_clique(
    clique: &Clique,
    delta: &[f64],
    offsets: &[usize],
    out: &mut Vec<f64>,
    separator_delta: &mut Vec<f64>,
) {
    separator_delta.clear();
    for &v in &clique.separator {
        separator_delta.extend_from_slice(&delta[offsets[v]..offsets[v + 1]]);
    }
    solve_conditional(clique, separator_delta, out);
}

/// Solves a clique's conditional for its frontal `delta` (into `out`) given
/// the separator's `delta`, stacked in separator order.
fn solve_conditional(clique: &Clique, separator_delta: &[f64], out: &mut Vec<f64>) {
    let fd = clique.frontal_dim;
    out.clear();
    out.extend_from_slice(&clique.rhs.as_slice()[..fd]);
    if !separator_delta.is_empty() {
        let rows = clique.matrix.nrows();
        let data = clique.matrix.as_slice();
        for (j, rhs) in out.iter_mut().enumerate() {
            *rhs -= dot(&data[j * rows + fd..(j + 1) * rows], separator_delta);
        }
    }
    solve_upper_transposed(&clique.matrix, out);
}

impl BayesTree {
    /// The `delta` of variable `v` that back-substituting every clique on
    /// the path from its root to its clique gives (the separator of a
    /// clique lies on that path); `dims` gives each variable's dimension.
    /// `None` if `v` has no clique.
    pub fn path_delta(&self, v: usize, dims: &[usize]) -> Option<Vec<f64>> {
        let mut path = Vec::new();
        let mut next = self.clique_of(v);
        while let Some(c) = next {
            path.push(c);
            next = self.clique(c).parent;
        }
        let mut solved: Vec<(usize, usize)> = Vec::new();
        let mut values = Vec::new();
        let mut separator_delta = Vec::new();
        let mut out = Vec::new();
        for &c in path.iter().rev() {
            let clique = self.clique(c);
            separator_delta.clear();
            for s in &clique.separator {
                let &(_, start) = solved.iter().find(|(u, _)| u == s)?;
                separator_delta.extend_from_slice(&values[start..start + dims[*s]]);
            }
            solve_conditional(clique, &separator_delta, &mut out);
            let mut k = 0;
            for &u in &clique.frontals {
                solved.push((u, values.len()));
                values.extend_from_slice(&out[k..k + dims[u]]);
                k += dims[u];
            }
        }
        let &(_, start) = solved.iter().find(|(u, _)| *u == v)?;
        Some(values[start..start + dims[v]].to_vec())
    }
}

/// The separator of every variable under elimination in `order`: the later
/// variables of its assigned items and of its elimination-tree children's
/// separators, sorted by position.
fn symbolic_separators(
    order: &[usize],
    position: &[usize],
    assigned: &[Vec<usize>],
    item_vars: &[&[usize]],
) -> Vec<Vec<usize>> {
    let m = order.len();
    let mut separators: Vec<Vec<usize>> = vec![Vec::new(); m];
    let mut etree_children: Vec<Vec<usize>> = vec![Vec::new(); m];
    // The position of the last variable whose separator took each variable.
    let mut mark: Vec<Option<usize>> = vec![None; m];
    for (p, &v) in order.iter().enumerate() {
        mark[v] = Some(p);
        let mut sep = Vec::new();
        let mut add = |l: usize, sep: &mut Vec<usize>| {
            if mark[l] != Some(p) {
                mark[l] = Some(p);
                sep.push(l);
            }
        };
        for &i in &assigned[v] {
            for &l in item_vars[i] {
                add(l, &mut sep);
            }
        }
        for &c in &etree_children[v] {
            for &l in &separators[c] {
                add(l, &mut sep);
            }
        }
        sep.sort_unstable_by_key(|&l| position[l]);
        if let Some(&parent) = sep.first() {
            etree_children[parent].push(v);
        }
        separators[v] = sep;
    }
    separators
}

/// Groups the eliminated variables into cliques, from the root down: a
/// variable joins its parent's clique when its separator is all of that
/// clique's variables. Children always come after their parent. Returns
/// the cliques and the clique of every local variable.
fn build_cliques(order: &[usize], separators: &[Vec<usize>]) -> (Vec<SymbolicClique>, Vec<usize>) {
    let grouped = |clique: Option<usize>| {
        clique.unwrap_or_else(|| unreachable!("a variable is grouped before those it separates"))
    };
    let mut cliques: Vec<SymbolicClique> = Vec::new();
    let mut clique_of = vec![None; order.len()];
    for &v in order.iter().rev() {
        let sep = &separators[v];
        let target = sep.first().map(|&parent| grouped(clique_of[parent]));
        match target {
            Some(pc) if cliques[pc].frontals.len() + cliques[pc].separator.len() == sep.len() => {
                cliques[pc].frontals.push(v);
                clique_of[v] = Some(pc);
            }
            _ => {
                cliques.push(SymbolicClique {
                    frontals: vec![v],
                    separator: sep.clone(),
                    parent: target,
                });
                clique_of[v] = Some(cliques.len() - 1);
            }
        }
    }
    for c in &mut cliques {
        c.frontals.reverse();
    }
    (cliques, clique_of.into_iter().map(grouped).collect())
}

/// Spare matrix storage, by capacity.
#[derive(Clone, Debug, Default)]
struct Buffers(BTreeMap<usize, Vec<Vec<f64>>>);

impl Buffers {
    /// Keeps `buffer` for reuse.
    fn give(&mut self, buffer: Vec<f64>) {
        self.0.entry(buffer.capacity()).or_default().push(buffer);
    }

    /// The smallest spare buffer with room for `len` numbers and at most
    /// half as much again, as it was given, or a new empty one with a
    /// quarter more room (a clique often grows a little when it is
    /// rebuilt). The bound keeps a small clique from holding the storage of
    /// a large one for as long as it lives: a clique matrix keeps its
    /// buffer's whole capacity.
    fn spare(&mut self, len: usize) -> Vec<f64> {
        let spare = self
            .0
            .range_mut(len..=len + len / 2)
            .next()
            .and_then(|(&capacity, list)| {
                let buffer = list.pop();
                Some((capacity, list.is_empty(), buffer?))
            });
        match spare {
            Some((capacity, emptied, buffer)) => {
                if emptied {
                    self.0.remove(&capacity);
                }
                buffer
            }
            None => Vec::with_capacity(len + len / 4),
        }
    }

    /// An empty buffer with room for `len` numbers. It is filled by
    /// extending it, so that no number is written twice.
    fn take(&mut self, len: usize) -> Vec<f64> {
        let mut buffer = self.spare(len);
        buffer.clear();
        buffer
    }

    /// A buffer of `len` numbers that keeps what it held where it held
    /// anything (zeros elsewhere), for storage whose every entry that is
    /// read is written first.
    fn take_stale(&mut self, len: usize) -> Vec<f64> {
        let mut buffer = self.spare(len);
        buffer.truncate(len);
        buffer.resize(len, 0.0);
        buffer
    }

    /// Drops every spare buffer.
    fn clear(&mut self) {
        self.0.clear();
    }
}

/// Information scattered into a clique matrix.
#[derive(Clone, Copy)]
enum Source<'a> {
    /// A linearised factor.
    Factor(&'a LinearFactor),
    /// The marginal a child clique passes on its separator.
    Marginal(&'a Clique),
}

/// Each variable of `f` with its first column in the factor and its
/// dimension: `(variable, start, dim)`.
fn factor_blocks(f: &LinearFactor) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
    f.vars.iter().enumerate().map(|(k, &v)| {
        let (start, dim) = f.block(k);
        (v, start, dim)
    })
}

/// Each separator variable of `c` with its first column in the clique's
/// marginal and its dimension: `(variable, start, dim)`.
fn marginal_blocks<'a>(
    c: &'a Clique,
    dims: &'a [usize],
) -> impl Iterator<Item = (usize, usize, usize)> + 'a {
    c.separator.iter().scan(0, move |start, &v| {
        let block = (v, *start, dims[v]);
        *start += dims[v];
        Some(block)
    })
}

/// Builds the clique of `frontals | separator` from its information
/// sources with `factorization`; returns it with the regularised frontal
/// variables. `first_rows` is `None` for every variable on entry and on
/// return (it holds the first row of each of the clique's variables while
/// the matrix is assembled); the clique matrix is built in storage from
/// `buffers`.
#[allow(clippy::too_many_arguments)]
fn eliminate_clique(
    frontals: Vec<usize>,
    separator: Vec<usize>,
    sources: &[Source<'_>],
    dims: &[usize],
    factorization: Factorization,
    first_rows: &mut [Option<usize>],
    buffers: &mut Buffers,
) -> (Clique, Vec<usize>) {
    let mut n = 0;
    for &v in frontals.iter().chain(&separator) {
        first_rows[v] = Some(n);
        n += dims[v];
    }
    let fd: usize = frontals.iter().map(|&v| dims[v]).sum();
    let eliminated = match factorization {
        Factorization::Cholesky => eliminate_information(n, fd, sources, dims, first_rows, buffers),
        Factorization::Qr => eliminate_jacobian(n, fd, sources, dims, first_rows, buffers),
    };
    for &v in frontals.iter().chain(&separator) {
        first_rows[v] = None;
    }
    let mut regularized = Vec::new();
    if !eliminated.regularized.is_empty() {
        let mut start = 0;
        for &v in &frontals {
            let end = start + dims[v];
            if eliminated
                .regularized
                .iter()
                .any(|c| (start..end).contains(c))
            {
                regularized.push(v);
            }
            start = end;
        }
    }
    let clique = Clique {
        frontals,
        separator,
        frontal_dim: fd,
        matrix: DMatrix::from_vec(n, n, eliminated.matrix),
        rhs: eliminated.rhs,
        parent: None,
        children: Vec::new(),
        generation: 0,
    };
    (clique, regularized)
}

/// The numbers of an eliminated clique of `n` scalar variables, `f` of
/// them frontal.
struct EliminatedClique {
    /// Column-major `n x n`: `[R^T; S^T]` in the first `f` columns, the
    /// marginal on the separator in the trailing block (see
    /// [`Clique::matrix`]).
    matrix: Vec<f64>,
    /// `d`, then the marginal's vector.
    rhs: DVector<f64>,
    /// Frontal columns whose pivot was regularised.
    regularized: Vec<usize>,
}

/// The factor's information and vector; the factors of a Cholesky tree are
/// linearised in information form.
fn information_form(f: &LinearFactor) -> (&DMatrix<f64>, &DVector<f64>) {
    match &f.form {
        LinearForm::Information { info, eta } => (info, eta),
        LinearForm::Jacobian { .. } => {
            unreachable!("the factors of a Cholesky tree are in information form")
        }
    }
}

/// The factor's whitened Jacobian and right-hand side; the factors of a QR
/// tree are linearised in Jacobian form.
fn jacobian_form(f: &LinearFactor) -> (&DMatrix<f64>, &DVector<f64>) {
    match &f.form {
        LinearForm::Jacobian { a, b } => (a, b),
        LinearForm::Information { .. } => {
            unreachable!("the factors of a QR tree are in Jacobian form")
        }
    }
}

/// Cholesky elimination: scatters the sources' information into the lower
/// triangle of the `n x n` clique matrix (in storage from `buffers`, whose
/// strict upper triangle keeps whatever it held), eliminates the first
/// `fd` columns by partial Cholesky, which leaves the conditional in them
/// and the Schur complement in the trailing block. `position[v]` is the
/// first row of variable `v`.
fn eliminate_information(
    n: usize,
    fd: usize,
    sources: &[Source<'_>],
    dims: &[usize],
    position: &[Option<usize>],
    buffers: &mut Buffers,
) -> EliminatedClique {
    let mut storage = buffers.take_stale(n * n);
    for j in 0..n {
        storage[j * n + j..(j + 1) * n].fill(0.0);
    }
    let mut matrix = DMatrix::from_vec(n, n, storage);
    let mut rhs = DVector::<f64>::zeros(n);
    let mut target = Target {
        data: matrix.as_mut_slice(),
        rhs: rhs.as_mut_slice(),
        n,
        position,
        blocks: Vec::new(),
    };
    for source in sources {
        match *source {
            Source::Factor(f) => {
                let (info, eta) = information_form(f);
                target.add_lower(
                    factor_blocks(f),
                    info.as_slice(),
                    info.nrows(),
                    eta.as_slice(),
                );
            }
            Source::Marginal(c) => {
                let (fd, rows) = (c.frontal_dim, c.matrix.nrows());
                target.add_lower(
                    marginal_blocks(c, dims),
                    &c.matrix.as_slice()[fd * rows + fd..],
                    rows,
                    &c.rhs.as_slice()[fd..],
                );
            }
        }
    }
    let regularized = partial_cholesky(&mut matrix, &mut rhs, fd);
    EliminatedClique {
        matrix: matrix.data.into(),
        rhs,
        regularized,
    }
}

/// QR elimination: stacks the sources' rows `[A | b]` over the clique's
/// `n` columns (factors' whitened Jacobians, children's square-root
/// marginals `[R_m | d_m]`), triangularises them with Householder QR and
/// reads the conditional from the first `fd` rows and the square-root
/// marginal from the next `n - fd`. A frontal column whose squared
/// diagonal (its Cholesky pivot) falls below [`RELATIVE_PIVOT_TOLERANCE`]
/// of its squared stacked norm (the diagonal of `A^T A`) gets a row of
/// `sqrt(REGULARIZING_INFORMATION)` on it (the information the Cholesky
/// path adds to its pivot) and the triangle is re-triangularised with it.
/// Rows are scaled by -1 where needed for a non-negative diagonal.
fn eliminate_jacobian(
    n: usize,
    fd: usize,
    sources: &[Source<'_>],
    dims: &[usize],
    position: &[Option<usize>],
    buffers: &mut Buffers,
) -> EliminatedClique {
    let source_rows: usize = sources
        .iter()
        .map(|source| match *source {
            Source::Factor(f) => jacobian_form(f).0.nrows(),
            Source::Marginal(c) => c.matrix.nrows() - c.frontal_dim,
        })
        .sum();
    // At least `n` rows, so that the triangle has a row for every column.
    let rows = source_rows.max(n);
    let mut stacked = DMatrix::<f64>::zeros(rows, n + 1);
    let mut row = 0;
    let mut stack = |blocks: &mut dyn Iterator<Item = (usize, usize, usize)>,
                     a: DMatrixView<'_, f64>,
                     b: DVectorView<'_, f64>| {
        let height = a.nrows();
        for (v, start, dim) in blocks {
            stacked
                .view_mut((row, first_row(position, v)), (height, dim))
                .copy_from(&a.columns(start, dim));
        }
        stacked.view_mut((row, n), (height, 1)).copy_from(&b);
        row += height;
    };
    for source in sources {
        match *source {
            Source::Factor(f) => {
                let (a, b) = jacobian_form(f);
                stack(
                    &mut factor_blocks(f),
                    a.columns(0, a.ncols()),
                    b.rows(0, b.nrows()),
                );
            }
            Source::Marginal(c) => {
                let marginal = c.marginal();
                let height = marginal.nrows();
                stack(
                    &mut marginal_blocks(c, dims),
                    marginal,
                    c.rhs.rows(c.frontal_dim, height),
                );
            }
        }
    }
    let reference: Vec<f64> = (0..fd).map(|k| stacked.column(k).norm_squared()).collect();
    let mut triangle = stacked.qr().unpack_r();
    let mut regularized = Vec::new();
    for (k, &original) in reference.iter().enumerate() {
        let pivot = triangle[(k, k)] * triangle[(k, k)];
        if !(pivot > RELATIVE_PIVOT_TOLERANCE * original && original > 0.0) {
            regularized.push(k);
            let height = triangle.nrows();
            let mut augmented = triangle.insert_row(height, 0.0);
            augmented[(height, k)] = REGULARIZING_INFORMATION.sqrt();
            triangle = augmented.qr().unpack_r();
        }
    }
    for i in 0..n {
        if triangle[(i, i)] < 0.0 {
            triangle.row_mut(i).neg_mut();
        }
    }
    let mut matrix = buffers.take(n * n);
    for j in 0..n {
        matrix.extend((0..n).map(|i| match (j < fd, i >= fd) {
            (true, _) => triangle[(j, i)],
            (false, true) => triangle[(i, j)],
            (false, false) => 0.0,
        }));
    }
    EliminatedClique {
        matrix,
        rhs: DVector::from_fn(n, |i, _| triangle[(i, n)]),
        regularized,
    }
}

/// A clique matrix being assembled (column-major, `n x n`, lower triangle)
/// with its right-hand side; `position[v]` is the first row of variable `v`.
struct Target<'a> {
    data: &'a mut [f64],
    rhs: &'a mut [f64],
    n: usize,
    position: &'a [Option<usize>],
    /// Scratch: `(first target row, first source row, dimension)` of each
    /// variable of the source being added.
    blocks: Vec<(usize, usize, usize)>,
}

impl Target<'_> {
    /// Adds the symmetric information whose lower triangle is in the
    /// column-major `source` (`rows` rows) and whose vector is in `eta`;
    /// `blocks` gives each variable with its first row and dimension there.
    /// Blocks of the source's lower triangle that land in the target's
    /// upper triangle are added transposed.
    fn add_lower(
        &mut self,
        blocks: impl Iterator<Item = (usize, usize, usize)>,
        source: &[f64],
        rows: usize,
        eta: &[f64],
    ) {
        let n = self.n;
        let position = self.position;
        self.blocks.clear();
        for (v, start, dim) in blocks {
            let row = first_row(position, v);
            // Variables adjacent in both the source and the target are
            // added as one block (longer runs for the inner loops).
            match self.blocks.last_mut() {
                Some((to, from, d)) if *to + *d == row && *from + *d == start => {
                    *d += dim;
                }
                _ => self.blocks.push((row, start, dim)),
            }
        }
        let data = &mut *self.data;
        for (a, &(ja, sa, da)) in self.blocks.iter().enumerate() {
            for (t, e) in self.rhs[ja..ja + da].iter_mut().zip(&eta[sa..sa + da]) {
                *t += e;
            }
            for c in 0..da {
                let from = &source[(sa + c) * rows + sa + c..(sa + c) * rows + sa + da];
                let to = &mut data[(ja + c) * n + ja + c..(ja + c) * n + ja + da];
                add_into(to, from);
            }
            for &(jb, sb, db) in &self.blocks[..a] {
                if ja > jb {
                    for c in 0..db {
                        let from = &source[(sb + c) * rows + sa..(sb + c) * rows + sa + da];
                        let to = &mut data[(jb + c) * n + ja..(jb + c) * n + ja + da];
                        add_into(to, from);
                    }
                } else {
                    for i in 0..da {
                        let to = &mut data[(ja + i) * n + jb..(ja + i) * n + jb + db];
                        for (c, t) in to.iter_mut().enumerate() {
                            *t += source[(sb + c) * rows + sa + i];
                        }
                    }
                }
            }
        }
    }
}

/// The first row (and column) of variable `v` in the clique matrix being
/// assembled, from the `position` that [`eliminate_clique`] sets for the
/// clique's variables.
fn first_row(position: &[Option<usize>], v: usize) -> usize {
    position[v].unwrap_or_else(|| unreachable!("variable {v} is in the clique"))
}

/// `to += from`, elementwise over the common length.
fn add_into(to: &mut [f64], from: &[f64]) {
    for (t, x) in to.iter_mut().zip(from) {
        *t += x;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spare_buffer_goes_only_to_a_clique_of_at_least_two_thirds_its_size() {
        let mut buffers = Buffers::default();
        buffers.give(Vec::with_capacity(900));
        let small = buffers.take(100);
        assert!(
            small.capacity() < 900,
            "a small clique got the large buffer"
        );
        let large = buffers.take(600);
        assert_eq!(large.capacity(), 900, "the buffer fits and is reused");
        assert!(buffers.0.is_empty());
    }

    /// A factor over `vars` (dimensions from `dims`) with Jacobian `a` and
    /// right-hand side `b`, in the form `factorization` reads.
    fn factor(
        vars: &[usize],
        dims: &[usize],
        a: DMatrix<f64>,
        b: DVector<f64>,
        factorization: Factorization,
    ) -> LinearFactor {
        let offsets = vars
            .iter()
            .scan(0, |start, &v| {
                let first = *start;
                *start += dims[v];
                Some(first)
            })
            .collect();
        let form = match factorization {
            Factorization::Cholesky => LinearForm::Information {
                info: a.tr_mul(&a),
                eta: a.tr_mul(&b),
            },
            Factorization::Qr => LinearForm::Jacobian { a: a.clone(), b },
        };
        LinearFactor {
            vars: vars.to_vec(),
            offsets,
            dim: a.ncols(),
            form,
            cost: 0.0,
        }
    }

    fn numbers(rows: usize, cols: usize, seed: usize) -> DMatrix<f64> {
        DMatrix::from_fn(rows, cols, |i, j| {
            (((i + 3) * (j + 5) * (seed + 7)) % 11) as f64 / 3.0 - 1.5
                + if i == j { 2.0 } else { 0.0 }
        })
    }

    /// Eliminates frontals `[0, 1]` over separator `[2]` (dimensions 3, 3,
    /// 2) from two factors; variable 1's last component is constrained by
    /// nothing.
    fn eliminate(factorization: Factorization) -> (Clique, Vec<usize>) {
        let dims = [3, 3, 2];
        let mut first = numbers(5, 6, 1);
        first.column_mut(5).fill(0.0);
        let mut second = numbers(4, 5, 2);
        second.column_mut(2).fill(0.0);
        let factors = [
            factor(
                &[0, 1],
                &dims,
                first,
                DVector::from_fn(5, |i, _| i as f64 - 2.0),
                factorization,
            ),
            factor(
                &[1, 2],
                &dims,
                second,
                DVector::from_fn(4, |i, _| 1.0 - i as f64),
                factorization,
            ),
        ];
        let sources: Vec<Source<'_>> = factors.iter().map(Source::Factor).collect();
        eliminate_clique(
            vec![0, 1],
            vec![2],
            &sources,
            &dims,
            factorization,
            &mut [None; 3],
            &mut Buffers::default(),
        )
    }

    #[test]
    fn qr_and_cholesky_cliques_have_the_same_conditional_and_marginal() {
        let (cholesky, cholesky_regularized) = eliminate(Factorization::Cholesky);
        let (qr, qr_regularized) = eliminate(Factorization::Qr);
        assert_eq!(cholesky_regularized, vec![1]);
        assert_eq!(qr_regularized, vec![1]);
        let fd = 6;
        let lower = |c: &Clique| {
            DMatrix::from_fn(8, fd, |i, j| if i >= j { c.matrix[(i, j)] } else { 0.0 })
        };
        assert!((lower(&cholesky) - lower(&qr)).norm() < 1e-10);
        assert!((cholesky.rhs.rows(0, fd) - qr.rhs.rows(0, fd)).norm() < 1e-10);
        let marginal = cholesky.marginal();
        let info = marginal.lower_triangle() + marginal.lower_triangle().transpose()
            - DMatrix::from_diagonal(&marginal.diagonal());
        let root = qr.marginal().clone_owned();
        assert_eq!(root[(1, 0)], 0.0, "upper triangular");
        assert!((root.tr_mul(&root) - info).norm() < 1e-10);
        let eta = root.tr_mul(&qr.rhs.rows(fd, 2));
        assert!((eta - cholesky.rhs.rows(fd, 2)).norm() < 1e-10);
    }
}
