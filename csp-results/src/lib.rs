//! `csp-results`: from run directories to the results table, CSP against PEARL's neural
//! actor on every family: the table, the learning curves and the policies the inference
//! benchmark compiles in.
//!
//! Data flow, one module per step:
//!
//! ```text
//! runs/matrix/<family>/<policy>/seed<S>/      csp-train run directories (tools/run_matrix.sh)
//!   runs.rs      find them; read each run's configuration and newest checkpoint
//!   summary.rs   once per checkpoint: the evaluation protocol (csp-train's `evaluate_tasks`,
//!                the deployed policy) on the test and train tasks, a random policy on the test
//!                tasks, and for CSP every test task exported and verified (csp-export's
//!                `export_task`, as `csp-export --all-test-tasks --stats`) -> <run>/summary.json
//!                and <run>/export/task-NN.json
//!   table.rs     mean and standard deviation over seeds per family -> table.md, table.csv
//!   curves.rs    metrics.csv test returns against env steps, both methods -> curves/*.png
//!   policies.rs  one exported CSP policy per family -> policies/ (the JSON, and the Rust
//!                printed from it; benches/inference.rs compiles the Rust in and loads the
//!                JSON into csp-runtime)
//!   inference.rs the CSV benches/inference.rs writes -> the table's inference columns
//!   records.rs   each tabulated run without its checkpoints -> runs/<family>/<setting>/
//!                <policy>/seed<S>/ (read back like runs: the table outlives the run dirs)
//! ```
//!
//! Why a summary file per run: evaluating and exporting is the expensive part (seconds to
//! minutes per run, MuJoCo for four families), and it depends only on the checkpoint. A run's
//! summary is computed the first time a table includes it (or by `csp-results RUN
//! --summary-only`, on the build with MuJoCo); the table is then rebuilt from the summaries in
//! a second, and a summary is recomputed only when its run has a newer checkpoint or other
//! evaluation options.

pub mod curves;
/// Shared with benches/inference.rs, which writes the CSV this crate reads.
pub mod inference;
pub mod policies;
pub mod records;
pub mod runs;
pub mod summary;
pub mod table;
