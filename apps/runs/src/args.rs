//! Checks of command-line lists that every application's CLI shares.

/// Refuses a list flag that names an item twice (`--seeds 0,0`): the grid would hold
/// each of its runs twice and price them twice.
pub fn refuse_repeats<T: PartialEq + std::fmt::Display>(
    flag: &str,
    items: &[T],
) -> Result<(), String> {
    for (i, item) in items.iter().enumerate() {
        if items[..i].contains(item) {
            return Err(format!("{flag} lists `{item}` twice"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeat_is_named_and_distinct_items_pass() {
        assert_eq!(
            refuse_repeats("--seeds", &[0, 1, 0]),
            Err("--seeds lists `0` twice".to_string())
        );
        assert!(refuse_repeats("--cases", &["case33bw", "case69"]).is_ok());
        assert!(refuse_repeats::<u64>("--seeds", &[]).is_ok());
    }
}
