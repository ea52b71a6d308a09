//! pf-core
