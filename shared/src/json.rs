//! Reading back what serde_json writes for non-finite floats.
//!
//! serde_json writes NaN and ±inf as `null`, so the report or summary of a
//! diverging run has `null` where a metric's plain `f64` stands, and a
//! strict read fails on it. Read through [`Lenient`], a `null` where an `f64` is expected becomes NaN (the
//! kind of non-finite value is already lost in the file), and a `null` where
//! an `Option` is expected stays `None`, so writing the value again gives the
//! same JSON.

use serde::de::{self, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde::forward_to_deserialize_any;
use serde_json::Value;

/// Parse `text` as a `T`, reading a `null` float as NaN.
pub fn from_str_lenient<T: serde::de::DeserializeOwned>(
    text: &str,
) -> Result<T, serde_json::Error> {
    let value: Value = serde_json::from_str(text)?;
    T::deserialize(Lenient(value))
}

/// A JSON value to deserialize with `null` read as NaN for floats.
pub struct Lenient(pub Value);

impl<'de> de::Deserializer<'de> for Lenient {
    type Error = serde_json::Error;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Array(items) => visitor.visit_seq(Items(items.into_iter())),
            Value::Object(map) => visitor.visit_map(Entries {
                entries: map.into_iter(),
                value: None,
            }),
            scalar => de::Deserializer::deserialize_any(scalar, visitor),
        }
    }

    fn deserialize_f64<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Null => visitor.visit_f64(f64::NAN),
            other => de::Deserializer::deserialize_f64(other, visitor),
        }
    }

    fn deserialize_f32<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        self.deserialize_f64(visitor)
    }

    fn deserialize_option<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Self::Error> {
        match self.0 {
            Value::Null => visitor.visit_none(),
            other => visitor.visit_some(Lenient(other)),
        }
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        visitor: V,
    ) -> Result<V::Value, Self::Error> {
        visitor.visit_newtype_struct(self)
    }

    /// Externally tagged enums are read strictly: the summary has none with
    /// float fields.
    fn deserialize_enum<V: Visitor<'de>>(
        self,
        name: &'static str,
        variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Self::Error> {
        de::Deserializer::deserialize_enum(self.0, name, variants, visitor)
    }

    forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 char str string bytes byte_buf
        unit unit_struct seq tuple tuple_struct map struct identifier ignored_any
    }
}

struct Items(std::vec::IntoIter<Value>);

impl<'de> SeqAccess<'de> for Items {
    type Error = serde_json::Error;

    fn next_element_seed<T: DeserializeSeed<'de>>(
        &mut self,
        seed: T,
    ) -> Result<Option<T::Value>, Self::Error> {
        self.0
            .next()
            .map(|v| seed.deserialize(Lenient(v)))
            .transpose()
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.0.len())
    }
}

struct Entries {
    entries: serde_json::map::IntoIter,
    /// The value of the key last read.
    value: Option<Value>,
}

impl<'de> MapAccess<'de> for Entries {
    type Error = serde_json::Error;

    fn next_key_seed<K: DeserializeSeed<'de>>(
        &mut self,
        seed: K,
    ) -> Result<Option<K::Value>, Self::Error> {
        let Some((key, value)) = self.entries.next() else {
            return Ok(None);
        };
        self.value = Some(value);
        seed.deserialize(Lenient(Value::String(key))).map(Some)
    }

    fn next_value_seed<V: DeserializeSeed<'de>>(
        &mut self,
        seed: V,
    ) -> Result<V::Value, Self::Error> {
        let value = self
            .value
            .take()
            .ok_or_else(|| de::Error::custom("a map value was asked for before its key"))?;
        seed.deserialize(Lenient(value))
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.entries.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize, PartialEq)]
    struct Sample {
        plain: f64,
        optional: Option<f64>,
        nested: Vec<Inner>,
        count: u64,
    }

    #[derive(Debug, Deserialize, PartialEq)]
    struct Inner {
        v: f64,
    }

    #[test]
    fn null_reads_as_nan_where_a_float_is_due_and_as_none_where_an_option_is() {
        let v = serde_json::json!({
            "plain": null, "optional": null, "nested": [{"v": null}, {"v": 2.5}], "count": 3
        });
        let s = Sample::deserialize(Lenient(v)).expect("reads");
        assert!(s.plain.is_nan());
        assert_eq!(s.optional, None);
        assert!(s.nested[0].v.is_nan());
        assert_eq!(s.nested[1].v, 2.5);
        assert_eq!(s.count, 3);
    }

    #[test]
    fn a_null_count_is_still_an_error() {
        let v = serde_json::json!({"plain": 1.0, "optional": 1.0, "nested": [], "count": null});
        assert!(Sample::deserialize(Lenient(v)).is_err());
    }
}
