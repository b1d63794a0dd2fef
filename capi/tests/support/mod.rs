//! Shared by the tests and examples of tmnet-lite-capi (included with `#[path]`): a small
//! random-weights model and a reader/writer for the raw PAM images the C example reads.
#![allow(dead_code)]

pub mod model;
pub mod pam;
