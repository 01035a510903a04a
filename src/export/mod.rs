//! What the command line prints and writes, one module per format: [`text`] (tables
//! for the terminal), [`markdown`], [`csv`], [`json`], and [`report`] (the report
//! directory: Markdown, charts, CSV, JSON).

pub mod csv;
pub mod json;
pub mod markdown;
pub mod report;
pub mod text;
