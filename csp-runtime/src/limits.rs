//! Named limits on what the parsers accept.
//!
//! Every limit exists so that no input, however large or adversarial, can make the runtime
//! overflow its stack, allocate without bound, or take unbounded time. They are far above what a
//! pruned CSP network produces (architecture A gives trees of depth about 14 and a few dozen nodes
//! per action), and both formats enforce the same values, so a policy accepted by one format can
//! always be written in the other.

/// Deepest expression tree accepted, counted in nodes from a formula's root to its deepest leaf
/// (the leaf itself included; `tanh` is not counted), and also the deepest nesting of
/// parentheses and calls in the text format.
///
/// 48 keeps recursion in the tree evaluator, the compiler, `Drop`, `Clone` and `PartialEq` shallow,
/// and keeps the JSON form (two JSON levels per tree level) under serde_json's own nesting limit
/// of 128.
pub const MAX_DEPTH: usize = 48;

/// Most action dimensions (formulas) in one policy.
pub const MAX_ACTIONS: usize = 64;

/// Most observation variables in one policy (`x0` .. `x1023`).
pub const MAX_OBS: usize = 1024;

/// Most expression nodes in one policy, all formulas together.
pub const MAX_NODES: usize = 1 << 16;

/// Most values in the task context `z`.
pub const MAX_Z: usize = 256;

/// Most named task parameters.
pub const MAX_TASK_PARAMS: usize = 256;

/// Longest name (family, observation, task parameter), in bytes.
pub const MAX_NAME_LEN: usize = 64;

/// Longest text policy accepted, in bytes: a policy of [`MAX_NODES`] nodes with 17-digit
/// constants prints in less (about 52 bytes per node at worst).
pub const MAX_TEXT_LEN: usize = 4 << 20;

/// Longest JSON policy accepted, in bytes (about 90 bytes per node at worst).
pub const MAX_JSON_LEN: usize = 16 << 20;

/// Longest string token of a JSON policy, in bytes as written (quotes excluded). The longest
/// string a valid policy has is a name of [`MAX_NAME_LEN`] bytes, six times longer at most when
/// written with `\u` escapes; a longer string is refused before anything is read, since
/// serde_json would unescape it into a buffer of its own length.
pub const MAX_JSON_STRING_LEN: usize = 1024;

/// Most heap memory the parsers hold at once while reading one input (the input itself not
/// counted), in bytes, for every input within [`MAX_TEXT_LEN`] or [`MAX_JSON_LEN`], whether it
/// is accepted or refused: 16 MiB.
///
/// Both parsers check every limit as they read, so what they hold is the policy being built,
/// at most [`MAX_NODES`] nodes, never a document larger than the policy it describes: JSON is
/// deserialized straight into the policy (no `serde_json::Value` in between) and refused at the
/// first node, weight or list item past a limit, and the text parser counts the variables and
/// calls a formula writes. `tests/memory.rs` measures the peak with a counting allocator on the
/// largest valid policies (3 to 5 MiB) and on inputs of the size limit built to allocate in
/// proportion to their length (a million arguments, wide or deep arrays, long strings: under
/// 5 MiB).
pub const MAX_PARSE_MEMORY: usize = 16 << 20;
