//! Topology modification: seeded surface sampling, per-face error pruning with the authors' cleanup,
//! boundary extraction and boundary refinement.
//!
//! The face array of the template never changes; each stage flips entries of a per-face `alive`
//! mask (`true` = kept), which carries over from stage to stage (topology only ever shrinks).
//!
//! One stage, as the pipeline runs it:
//! ```text
//! let mut rng = SplitMix64::for_stage(seed, stage);                       // rng
//! let s = sample_surface(&v, &faces, &alive, 10_000, 0, &mut rng)?;       // sampling
//! let e = /* estimator MLP at features::estimator_rows(input, &s.points, stretch) */;
//! let fe = face_errors(faces.len(), &s.face, &e);                         // prune
//! prune(&mut alive, &fe, tau);        // tau = 0.1 (stage 1), 0.05 (stage 2)
//! cleanup(&faces, &mut alive);
//! // stage 3:
//! let pairs = boundary_pairs(&faces, &alive);                             // boundary
//! let x = boundary_refine_inputs(&v, &pairs);  /* refine MLP at x -> alpha_beta */
//! refine::apply(&mut v, &pairs, &alpha_beta);                             // refine
//! ```
//!
//! Public: [`sampling`] (the seeded surface sampling of `docs/sampling.md`), [`rng`] (its
//! SplitMix64 stream) and [`boundary`] (the open boundary of a face mask). The pruning (`prune`),
//! the refinement (`refine`), the estimator features (`features`) and the face stretch (`stretch`)
//! are the pipeline's and public only with the unstable `internals` feature (the trainer and the
//! tests mirror them).
//!
//! Memory: [`sample_surface`] returns an [`ErrorKind::OutOfMemory`](crate::ErrorKind::OutOfMemory)
//! error when a buffer cannot be allocated. The other functions keep their plain return types and
//! panic with that error's message instead; the pipeline (`crate::pipeline`) runs crate-internal
//! fallible versions of them, so a reconstruction never panics or aborts for lack of memory there.
#![forbid(unsafe_code)]

pub mod boundary;
pub mod rng;
pub mod sampling;
internal_mod! {
    mod features;
    mod prune;
    mod refine;
    mod stretch;
}

#[cfg(test)]
mod tests;

pub use boundary::{boundary_edges, boundary_loops, boundary_pairs, boundary_vertices};
#[cfg(feature = "internals")]
pub use prune::{cleanup, face_errors, prune, CleanupReport};
#[cfg(feature = "internals")]
pub use refine::boundary_refine_inputs;
pub use rng::SplitMix64;
pub use sampling::{sample_surface, Samples};
