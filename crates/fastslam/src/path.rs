//! Particle paths in a shared ancestry tree.
//!
//! Each step appends one node per particle that points to its parent; the
//! particles that resampling duplicates share their whole history, and a
//! history no surviving particle descends from is freed. Every particle's
//! full path can be read back from its head, as GMapping's trajectory nodes.

use diptych_geometry::Se2;
use std::sync::Arc;

/// One pose of a path, with the landmark chosen for each observation of
/// its step (`None` where the observation was rejected).
#[derive(Debug)]
pub struct PathNode {
    pose: Se2,
    associations: Vec<Option<u64>>,
    depth: usize,
    parent: Option<Arc<PathNode>>,
}

impl PathNode {
    /// The pose of this node (`world_from_body`).
    pub fn pose(&self) -> &Se2 {
        &self.pose
    }
    /// The landmark ids chosen for the observations of this node's step.
    pub fn associations(&self) -> &[Option<u64>] {
        &self.associations
    }
}

impl Drop for PathNode {
    /// Frees a long chain iteratively, so that dropping a path of a million
    /// steps does not overflow the stack.
    fn drop(&mut self) {
        let mut next = self.parent.take();
        while let Some(node) = next {
            match Arc::try_unwrap(node) {
                Ok(mut owned) => next = owned.parent.take(),
                Err(_) => break,
            }
        }
    }
}

/// A particle's path: a pointer to the newest node of the ancestry tree.
#[derive(Clone, Debug)]
pub struct ParticlePath {
    head: Arc<PathNode>,
}

impl ParticlePath {
    /// A path of one pose (the initial pose, step 0).
    pub fn start(pose: Se2) -> Self {
        Self {
            head: Arc::new(PathNode {
                pose,
                associations: Vec::new(),
                depth: 0,
                parent: None,
            }),
        }
    }

    /// This path extended by one step.
    pub fn extended(&self, pose: Se2, associations: Vec<Option<u64>>) -> Self {
        Self {
            head: Arc::new(PathNode {
                pose,
                associations,
                depth: self.head.depth + 1,
                parent: Some(Arc::clone(&self.head)),
            }),
        }
    }

    /// Number of poses (steps + 1).
    pub fn len(&self) -> usize {
        self.head.depth + 1
    }

    /// Always false: a path holds at least its initial pose.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The newest pose.
    pub fn last_pose(&self) -> Se2 {
        self.head.pose
    }

    /// Nodes from the newest back to the initial pose.
    pub fn nodes(&self) -> impl Iterator<Item = &PathNode> {
        std::iter::successors(Some(self.head.as_ref()), |node| node.parent.as_deref())
    }

    /// Poses from the initial one (index 0) to the newest.
    pub fn poses(&self) -> Vec<Se2> {
        let mut poses: Vec<Se2> = self.nodes().map(|n| n.pose).collect();
        poses.reverse();
        poses
    }

    /// Chosen landmark ids per step, index 0 = step 1.
    pub fn associations(&self) -> Vec<Vec<Option<u64>>> {
        let mut all: Vec<Vec<Option<u64>>> = self
            .nodes()
            .filter(|n| n.depth > 0)
            .map(|n| n.associations.clone())
            .collect();
        all.reverse();
        all
    }

    /// The node `lag` steps back (the oldest one if the path is shorter).
    pub fn ancestor(&self, lag: usize) -> &PathNode {
        let target = self.head.depth.saturating_sub(lag);
        self.nodes()
            .find(|n| n.depth == target)
            .unwrap_or(self.head.as_ref())
    }

    /// Whether two paths share the same newest node.
    pub fn same_head(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.head, &other.head)
    }
}

/// Number of distinct nodes among the paths' ancestors `lag` steps back: 1
/// means every particle descends from one pose there (path degeneracy,
/// Bailey et al. 2006).
pub fn distinct_ancestors(paths: &[&ParticlePath], lag: usize) -> usize {
    let mut pointers: Vec<*const PathNode> = paths
        .iter()
        .map(|p| p.ancestor(lag) as *const PathNode)
        .collect();
    pointers.sort_unstable();
    pointers.dedup();
    pointers.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_path_reads_back_and_drops_without_recursion() {
        let mut path = ParticlePath::start(Se2::new(0.0, 0.0, 0.0));
        for k in 1..200_000 {
            path = path.extended(Se2::new(k as f64, 0.0, 0.0), vec![Some(k as u64)]);
        }
        let poses = path.poses();
        assert_eq!(poses.len(), 200_000);
        assert_eq!(poses[1234].x(), 1234.0);
        assert_eq!(path.associations()[9], vec![Some(10)]);
        let sibling = path.extended(Se2::new(-1.0, 0.0, 0.0), Vec::new());
        let cousin = path.extended(Se2::new(-2.0, 0.0, 0.0), Vec::new());
        assert_eq!(distinct_ancestors(&[&sibling, &cousin], 0), 2);
        assert_eq!(distinct_ancestors(&[&sibling, &cousin], 1), 1);
        drop(path);
        drop(sibling);
        assert_eq!(cousin.len(), 200_001);
    }
}
