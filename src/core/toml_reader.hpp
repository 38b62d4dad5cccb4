#pragma once
// Reading one TOML table into an options struct, key by key, with messages
// that name the file, line, column, table and key (private to the library;
// the tracker options and the service configuration use it). Every key read
// is known; RejectUnknown() then refuses the rest.

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/toml_names.hpp"
#include "deptrack/core/error.hpp"
#include "deptrack/core/files.hpp"

namespace deptrack {

// "file:line:column" when the node knows its place, else "file".
inline std::string Where(const std::string& file, const toml::source_region& src) {
  return src.begin.line > 0 ? fmt::format("{}:{}:{}", file, src.begin.line, src.begin.column)
                            : file;
}

// `text` (a byte-order mark skipped) as a TOML document; a syntax error is
// a ConfigError at "file:line:column".
inline toml::table ParseTomlConfig(std::string_view text, const std::string& source_name) {
  try {
    return toml::parse(files::StripBom(text), source_name);
  } catch (const toml::parse_error& e) {
    throw ConfigError(
        fmt::format("{}: TOML syntax error: {}", Where(source_name, e.source()), e.description()));
  }
}

// doc's table `name`, or null when absent; ConfigError at its place when
// `name` is there but not a table.
inline const toml::table* SubTable(const toml::table& doc, std::string_view name,
                                   const std::string& file) {
  const toml::node* n = doc.get(name);
  if (n == nullptr) return nullptr;
  if (!n->is_table())
    throw ConfigError(fmt::format("{}: '{}' must be a table [{}], not {}", Where(file, n->source()),
                                  name, name, TomlTypeName(*n)));
  return n->as_table();
}

template <typename E>
using EnumNames = std::initializer_list<std::pair<std::string_view, E>>;

// One reader per key type; each knows the field it fills.
class TomlOptionReader {
 public:
  // `name` is the table's, for messages ("tracker" → "[tracker]: ...").
  TomlOptionReader(const toml::table& table, std::string file, std::string name)
      : table_(table), file_(std::move(file)), name_(std::move(name)) {}

  void ReadInt(std::string_view key, int& field) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    if (!n->is_integer()) WrongType(key, *n, "an integer");
    const std::int64_t v = n->as_integer()->get();
    if (v < -1'000'000'000 || v > 1'000'000'000) {
      Fail(n->source(), fmt::format("key '{}' = {} is out of range", key, v));
    }
    field = static_cast<int>(v);
  }
  // Integers are accepted where a real number is expected (TOML writes 12 for 12.0).
  void ReadNumber(std::string_view key, double& field) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    if (!n->is_number()) WrongType(key, *n, "a number");
    const double v = n->value<double>().value();
    if (!std::isfinite(v)) {
      Fail(n->source(), fmt::format("key '{}' must be a finite number, not {}", key, v));
    }
    field = v;
  }
  void ReadString(std::string_view key, std::string& field) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    if (!n->is_string()) WrongType(key, *n, "a string");
    field = n->as_string()->get();
  }
  // A key the caller reads itself (a sub-table, an array of tables).
  void Allow(std::string_view key) { Known(key); }
  const toml::table& table() const { return table_; }
  const std::string& file() const { return file_; }
  void ReadBool(std::string_view key, bool& field) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    if (!n->is_boolean()) WrongType(key, *n, "a boolean (true or false)");
    field = n->as_boolean()->get();
  }
  template <typename E>
  void ReadEnum(std::string_view key, E& field, const EnumNames<E>& names) {
    Known(key);
    const toml::node* n = table_.get(key);
    if (n == nullptr) return;
    std::string list;
    for (const auto& [name, value] : names)
      list += (list.empty() ? "\"" : ", \"") + std::string(name) + "\"";
    if (!n->is_string()) WrongType(key, *n, "one of " + list);
    const std::string& s = n->as_string()->get();
    for (const auto& [name, value] : names) {
      if (s == name) {
        field = value;
        return;
      }
    }
    Fail(n->source(), fmt::format("key '{}' = \"{}\" is not one of {}", key, s, list));
  }

  // Each reads the key when present (the field keeps its default
  // otherwise) and, with an echo table, records the value in effect.
  void Int(std::string_view key, int& field) {
    ReadInt(key, field);
    Echo(key, static_cast<std::int64_t>(field));
  }
  void Number(std::string_view key, double& field) {
    ReadNumber(key, field);
    Echo(key, field);
  }
  void String(std::string_view key, std::string& field) {
    ReadString(key, field);
    Echo(key, field);
  }
  void Bool(std::string_view key, bool& field) {
    ReadBool(key, field);
    Echo(key, field);
  }
  template <typename E>
  void Enum(std::string_view key, E& field, const EnumNames<E>& names) {
    ReadEnum(key, field, names);
    for (const auto& [name, value] : names)
      if (value == field) Echo(key, std::string(name));
  }
  // Where the values in effect are recorded (nullptr: nowhere).
  void EchoTo(toml::table* echo) { echo_ = echo; }

  // After every key was read: anything else in the table is unknown.
  void RejectUnknown() const {
    for (auto&& [key, node] : table_) {
      if (std::find(known_.begin(), known_.end(), key.str()) == known_.end()) {
        std::string list;
        for (auto k : known_) list += (list.empty() ? "" : ", ") + std::string(k);
        Fail(key.source(), fmt::format("unknown key '{}' (known keys: {})", key.str(), list));
      }
    }
  }
  [[noreturn]] void Fail(const toml::source_region& src, const std::string& message) const {
    throw ConfigError(fmt::format("{}: [{}]: {}", Where(file_, src), name_, message));
  }
  // An options struct's Validate() message, which starts with the field's
  // name (after `prefix`, e.g. "departure."): at that key's line, as
  // "key 'field' must ...". Nothing when `why` is empty.
  void Check(const std::string& why, std::string_view prefix = {}) const {
    if (why.empty()) return;
    std::string rest = why;
    if (!prefix.empty() && rest.rfind(prefix, 0) == 0) rest = rest.substr(prefix.size());
    const std::string key = rest.substr(0, rest.find(' '));
    FailAt(key, "key '" + key + "'" + rest.substr(key.size()));
  }
  // At the key's line when the file sets it, else at the table's.
  [[noreturn]] void FailAt(std::string_view key, const std::string& message) const {
    const toml::node* n = table_.get(key);
    Fail(n != nullptr ? n->source() : table_.source(), message);
  }
  const toml::source_region& source() const { return table_.source(); }

 private:
  void Known(std::string_view key) { known_.push_back(key); }
  template <typename V>
  void Echo(std::string_view key, V value) {
    if (echo_) echo_->insert_or_assign(key, std::move(value));
  }
  [[noreturn]] void WrongType(std::string_view key, const toml::node& n,
                              const std::string& expected) const {
    Fail(n.source(), fmt::format("key '{}' must be {}, not {}", key, expected, TomlTypeName(n)));
  }

  const toml::table& table_;
  std::string file_, name_;
  toml::table* echo_ = nullptr;
  std::vector<std::string_view> known_;
};

}  // namespace deptrack
