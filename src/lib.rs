//! Examples and end-to-end tests of the csp workspace live in `examples/` and `tests/`.
