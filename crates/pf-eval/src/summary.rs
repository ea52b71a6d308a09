//! Summaries over repeated runs, as `pf-replay sweep report` gives them: the mean of a
//! measure over a group's seeds ([`mean`], [`mean_some`]) and the ranking of parameter sets by
//! a measure averaged over the inputs ([`rank`]).

use std::collections::{BTreeMap, BTreeSet};

use crate::agreement::mean_from;

/// The mean of `values`; NaN for none.
pub fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = values.collect();
    mean_from(&v, 0)
}

/// The mean of `values` if every one is there; `None` for none or when one is missing.
pub fn mean_some(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<Option<f64>> = values.collect();
    if v.is_empty() || v.iter().any(Option::is_none) {
        return None;
    }
    Some(mean(v.into_iter().flatten()))
}

/// One group's value of the ranked measure: the parameter set's label, a key that tells
/// apart sets of one label (e.g. the parameters' hash and the binary), and the value (`None`
/// when the group lacks the measure).
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    /// The parameter set's name, as ranked.
    pub label: String,
    /// What else makes the set (sets with one label and two keys are ranked apart).
    pub set_key: String,
    /// The measure in this group (one input).
    pub value: Option<f64>,
}

/// Parameter sets by their value averaged over `inputs` inputs, best first (largest first if
/// `higher_is_better`); ties by label. A set lacking the value for some input, or not having
/// `inputs` values, is left out.
pub fn rank(entries: Vec<Entry>, inputs: usize, higher_is_better: bool) -> Vec<(String, f64)> {
    let mut by_set: BTreeMap<(String, String), Vec<f64>> = BTreeMap::new();
    let mut missing = BTreeSet::new();
    for e in entries {
        let key = (e.label, e.set_key);
        match e.value {
            Some(v) => by_set.entry(key).or_default().push(v),
            None => {
                missing.insert(key);
            }
        }
    }
    let mut ranking: Vec<(String, f64)> = by_set
        .into_iter()
        .filter(|(k, v)| !missing.contains(k) && v.len() == inputs)
        .map(|((label, _), v)| (label, mean(v.into_iter())))
        .collect();
    ranking.sort_by(|a, b| {
        let order = a.1.total_cmp(&b.1);
        let order = if higher_is_better {
            order.reverse()
        } else {
            order
        };
        order.then_with(|| a.0.cmp(&b.0))
    });
    ranking
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(label: &str, value: Option<f64>) -> Entry {
        Entry {
            label: label.to_owned(),
            set_key: String::new(),
            value,
        }
    }

    #[test]
    fn means_need_every_value() {
        assert_eq!(mean([1.0, 2.0, 6.0].into_iter()), 3.0);
        assert!(mean(std::iter::empty()).is_nan());
        assert_eq!(mean_some([Some(1.0), Some(3.0)].into_iter()), Some(2.0));
        assert_eq!(mean_some([Some(1.0), None].into_iter()), None);
        assert_eq!(mean_some(std::iter::empty()), None);
    }

    #[test]
    fn sets_rank_by_their_mean_over_complete_inputs() {
        let entries = vec![
            entry("a", Some(1.0)),
            entry("a", Some(3.0)),
            entry("b", Some(1.0)),
            entry("b", Some(1.0)),
            entry("c", Some(0.0)),
            entry("c", None),
            entry("d", Some(0.0)),
        ];
        assert_eq!(
            rank(entries.clone(), 2, false),
            vec![("b".to_owned(), 1.0), ("a".to_owned(), 2.0)]
        );
        assert_eq!(
            rank(entries, 2, true),
            vec![("a".to_owned(), 2.0), ("b".to_owned(), 1.0)]
        );
    }
}
