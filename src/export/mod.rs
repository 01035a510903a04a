//! What the command line prints and writes, one module per format: [`text`] (tables
//! for the terminal), [`csv`], [`json`]; the report directory and its Markdown are the
//! aggregation crate's (`famjoco_aggregate::report_dir`), shared with the Python package.

pub mod csv;
pub mod json;
pub mod text;
