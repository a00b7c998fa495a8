//! Task parameters as points of a normalised space.
//!
//! A task is a JSON object of numbers or arrays of numbers (cart-pole's force and pole length,
//! lunar lander's gravity, a MuJoCo task's per-element multipliers, Half-Cheetah's goal
//! velocity). [`TaskSpace`] flattens every task of a family the same way and standardises
//! each coordinate by its mean and standard deviation over the *train* tasks, dropping the
//! coordinates that never change (a MuJoCo world body's mass). Three things read tasks through
//! it, so they agree on what "the task" is:
//!
//! * the oracle context (`context = "oracle"`): z is the task's point in this space;
//! * the context ablation: the train task *farthest* from a test task, by Euclidean distance
//!   here;
//! * the linear probe: how much of a task's point a linear map can read from z.

use anyhow::{Result, bail};
use csp_envs::Task;
use serde_json::Value;

/// The standardised coordinates of a family's tasks, fitted on its train tasks.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskSpace {
    /// Name of each kept coordinate (`gravity`, `body_mass[2]`, `geom_friction[1][0]`).
    pub names: Vec<String>,
    /// Index of each kept coordinate in the flattened task.
    columns: Vec<usize>,
    mean: Vec<f64>,
    sd: Vec<f64>,
    /// Length of a flattened task.
    width: usize,
}

/// Every number of `task`, in key order (arrays element by element), with its name.
pub fn flatten(task: &Task) -> Result<Vec<(String, f64)>> {
    fn walk(name: String, v: &Value, out: &mut Vec<(String, f64)>) -> Result<()> {
        match v {
            Value::Number(n) => match n.as_f64() {
                Some(x) if x.is_finite() => out.push((name, x)),
                _ => bail!("task parameter `{name}` is not a finite number ({n})"),
            },
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    walk(format!("{name}[{i}]"), x, out)?;
                }
            }
            other => bail!("task parameter `{name}`: expected a number or an array, got {other}"),
        }
        Ok(())
    }
    let mut out = Vec::new();
    for (k, v) in &task.0 {
        walk(k.clone(), v, &mut out)?;
    }
    Ok(out)
}

impl TaskSpace {
    /// Fits the standardisation on `train` (at least two tasks).
    pub fn fit(train: &[Task]) -> Result<TaskSpace> {
        if train.len() < 2 {
            bail!(
                "a task space needs at least two train tasks, got {}",
                train.len()
            );
        }
        let rows: Vec<Vec<(String, f64)>> = train.iter().map(flatten).collect::<Result<_>>()?;
        let width = rows[0].len();
        for (i, r) in rows.iter().enumerate() {
            let same = r.len() == width && r.iter().zip(&rows[0]).all(|(a, b)| a.0 == b.0);
            if !same {
                bail!("train task {i} has other parameters than train task 0");
            }
        }
        let n = rows.len() as f64;
        let (mut names, mut columns, mut mean, mut sd) = (vec![], vec![], vec![], vec![]);
        for c in 0..width {
            let m = rows.iter().map(|r| r[c].1).sum::<f64>() / n;
            let v = rows.iter().map(|r| (r[c].1 - m).powi(2)).sum::<f64>() / n;
            // A coordinate that does not vary over the train tasks carries no information.
            if v.sqrt() > 1e-12 * m.abs().max(1.0) {
                names.push(rows[0][c].0.clone());
                columns.push(c);
                mean.push(m);
                sd.push(v.sqrt());
            }
        }
        if columns.is_empty() {
            bail!("the train tasks do not differ in any parameter");
        }
        Ok(TaskSpace {
            names,
            columns,
            mean,
            sd,
            width,
        })
    }

    /// Number of coordinates (the oracle context's dimension).
    pub fn dim(&self) -> usize {
        self.columns.len()
    }

    /// The standardised point of `task`.
    pub fn point(&self, task: &Task) -> Result<Vec<f64>> {
        let flat = flatten(task)?;
        if flat.len() != self.width {
            bail!(
                "task {} has {} parameter values, the family's tasks {}",
                serde_json::to_string(task).unwrap_or_default(),
                flat.len(),
                self.width
            );
        }
        Ok(self
            .columns
            .iter()
            .zip(self.mean.iter().zip(&self.sd))
            .map(|(&c, (m, s))| (flat[c].1 - m) / s)
            .collect())
    }

    /// [`point`](Self::point) in f32, as the networks read it.
    pub fn z(&self, task: &Task) -> Result<Vec<f32>> {
        Ok(self.point(task)?.into_iter().map(|v| v as f32).collect())
    }

    /// Index of the task of `among` farthest from `task` (Euclidean distance in this space).
    pub fn farthest(&self, task: &Task, among: &[Task]) -> Result<usize> {
        let p = self.point(task)?;
        let mut best = (0, f64::NEG_INFINITY);
        for (i, t) in among.iter().enumerate() {
            let q = self.point(t)?;
            let d: f64 = p.iter().zip(&q).map(|(a, b)| (a - b).powi(2)).sum();
            if d > best.1 {
                best = (i, d);
            }
        }
        Ok(best.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(json: &str) -> Task {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn standardises_on_the_train_tasks_and_drops_constant_coordinates() {
        let train = [
            task(r#"{"g": -4.0, "m": [1.0, 2.0]}"#),
            task(r#"{"g": -12.0, "m": [1.0, 4.0]}"#),
        ];
        let s = TaskSpace::fit(&train).unwrap();
        assert_eq!(s.names, ["g", "m[1]"]);
        assert_eq!(s.point(&train[0]).unwrap(), [1.0, -1.0]);
        assert_eq!(
            s.point(&task(r#"{"g": -8.0, "m": [9.0, 3.0]}"#)).unwrap(),
            [0.0, 0.0]
        );
        let far = s.farthest(&task(r#"{"g": -3.0, "m": [1.0, 2.0]}"#), &train);
        assert_eq!(far.unwrap(), 1);
    }

    #[test]
    fn refuses_tasks_of_another_shape() {
        let train = [task(r#"{"g": -4.0}"#), task(r#"{"g": -5.0}"#)];
        let s = TaskSpace::fit(&train).unwrap();
        let e = s.point(&task(r#"{"g": [1.0, 2.0]}"#)).unwrap_err();
        assert!(e.to_string().contains("2 parameter values"), "{e}");
        assert!(TaskSpace::fit(&train[..1]).is_err());
        let e = TaskSpace::fit(&[task(r#"{"g": 1}"#), task(r#"{"g": 1}"#)]).unwrap_err();
        assert!(e.to_string().contains("do not differ"), "{e}");
    }
}
