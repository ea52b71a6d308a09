//! pf-msgs
