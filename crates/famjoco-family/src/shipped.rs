//! The shipped family files and base models, embedded so the binary works from any
//! directory. The files live at the repository's top (`families/`, `models/`); this
//! crate reaches them through `data/`, symbolic links inside its own package (so the
//! package is self-contained: `cargo package` includes them).

/// The shipped family files, embedded so the binary works from any directory.
pub const SHIPPED_FAMILIES: &[(&str, &str)] = &[
    ("pendulum", include_str!("../data/families/pendulum.toml")),
    ("half_cheetah", include_str!("../data/families/half_cheetah.toml")),
    ("cartpole", include_str!("../data/families/cartpole.toml")),
    ("swimmer5", include_str!("../data/families/swimmer5.toml")),
    ("pendulum5", include_str!("../data/families/pendulum5.toml")),
];

/// The shipped base models (`models/`), by file name.
pub const SHIPPED_MODELS: &[(&str, &str)] = &[
    ("pendulum.xml", include_str!("../data/models/pendulum.xml")),
    ("half_cheetah.xml", include_str!("../data/models/half_cheetah.xml")),
    ("swimmer.xml", include_str!("../data/models/swimmer.xml")),
    ("cartpole.xml", include_str!("../data/models/cartpole.xml")),
];
