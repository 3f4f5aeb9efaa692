//! Values as table text.

/// A value as table text: numbers to `prec` places (integers whole), `–`
/// where there is none.
pub trait Cell {
    fn cell(&self, prec: usize) -> String;
}

impl Cell for f64 {
    /// Non-finite values are `null` in the summary: shown as none.
    fn cell(&self, prec: usize) -> String {
        let f = *self;
        if !f.is_finite() {
            "–".to_string()
        } else if f != 0.0 && (f.abs() < 1e-3 || f.abs() >= 1e6) {
            format!("{f:.prec$e}")
        } else {
            format!("{f:.prec$}")
        }
    }
}

impl Cell for u64 {
    fn cell(&self, _prec: usize) -> String {
        self.to_string()
    }
}

impl Cell for u32 {
    fn cell(&self, _prec: usize) -> String {
        self.to_string()
    }
}

impl Cell for String {
    fn cell(&self, _prec: usize) -> String {
        self.clone()
    }
}

impl<T: Cell> Cell for Option<T> {
    fn cell(&self, prec: usize) -> String {
        match self {
            Some(v) => v.cell(prec),
            None => "–".to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_format_numbers_and_gaps() {
        assert_eq!(None::<f64>.cell(3), "–");
        assert_eq!(f64::NAN.cell(3), "–");
        assert_eq!(12u64.cell(3), "12");
        assert_eq!(1.23456.cell(2), "1.23");
        assert_eq!(2e-5.cell(1), "2.0e-5");
        assert_eq!(0.0.cell(1), "0.0");
        assert_eq!(Some("exit status 0".to_string()).cell(0), "exit status 0");
    }
}
