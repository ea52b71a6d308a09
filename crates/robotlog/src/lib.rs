//! robotlog
