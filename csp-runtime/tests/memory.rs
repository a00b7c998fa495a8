//! The memory ceiling of the parsers: every input within the size limits is refused or parsed
//! without ever holding more than [`csp_runtime::limits::MAX_PARSE_MEMORY`] bytes of heap at
//! once, measured by a counting global allocator (the peak of bytes allocated and not yet freed
//! while one call runs, its input excluded).
//!
//! The inputs (`ceiling/mod.rs`) are the shapes that make a reader allocate in proportion to its
//! input: one linear combination with a million arguments, wide and deep arrays where
//! expressions belong, a long escaped string, and the largest valid policy of each format.

use csp_runtime::Policy;
use csp_runtime::limits::MAX_PARSE_MEMORY;

mod ceiling;
use ceiling::{Counting, Format};

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn inputs_within_the_size_limit_stay_under_the_memory_ceiling() {
    ceiling::check_all(MAX_PARSE_MEMORY, |format, input| match format {
        Format::Json => Policy::from_json(input).is_ok(),
        Format::Text => Policy::parse(input).is_ok(),
    });
}
