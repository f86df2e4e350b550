// A small JSON value with a bounded parser and a writer.
//
// Used for checkpoint headers (safetensors), configuration files, JSONL logs and reports.
// The parser is meant for untrusted input: it bounds nesting depth, rejects trailing bytes and
// returns InvalidArgument with the byte offset instead of crashing. Numbers are doubles.
// Object keys keep insertion order (reports read better that way).
#ifndef MIXMATCH_MODEL_UTIL_JSON_H_
#define MIXMATCH_MODEL_UTIL_JSON_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace mixmatch {

class Json {
 public:
  enum class Type { kNull, kBool, kNumber, kString, kArray, kObject };

  Json() = default;                                                           // null
  Json(bool b) : type_(Type::kBool), bool_(b) {}                              // NOLINT
  Json(double d) : type_(Type::kNumber), number_(d) {}                        // NOLINT
  Json(int i) : type_(Type::kNumber), number_(i) {}                           // NOLINT
  Json(int64_t i) : type_(Type::kNumber), number_(static_cast<double>(i)) {}  // NOLINT
  Json(std::string s) : type_(Type::kString), string_(std::move(s)) {}        // NOLINT
  Json(const char* s) : type_(Type::kString), string_(s) {}                   // NOLINT
  static Json Array() {
    Json j;
    j.type_ = Type::kArray;
    return j;
  }
  static Json Object() {
    Json j;
    j.type_ = Type::kObject;
    return j;
  }

  // REQUIRES for the accessors: the matching type. Checked with is_*().
  Type type() const { return type_; }
  bool is_null() const { return type_ == Type::kNull; }
  bool is_bool() const { return type_ == Type::kBool; }
  bool is_number() const { return type_ == Type::kNumber; }
  bool is_string() const { return type_ == Type::kString; }
  bool is_array() const { return type_ == Type::kArray; }
  bool is_object() const { return type_ == Type::kObject; }
  bool as_bool() const { return bool_; }
  double as_number() const { return number_; }
  const std::string& as_string() const { return string_; }
  const std::vector<Json>& items() const { return items_; }
  const std::vector<std::pair<std::string, Json>>& members() const { return members_; }

  // Array append / object set (replaces an existing key). Turn a null into the container.
  Json& push_back(Json v);
  Json& set(absl::string_view key, Json v);
  // Object lookup: nullptr when absent or not an object.
  const Json* find(absl::string_view key) const;

  // indent < 0: compact one line; otherwise pretty-printed with that many spaces. Numbers are
  // written with nine significant digits (integral ones below 1e15 as integers); writing what
  // Parse read from a Dump gives the same text.
  std::string Dump(int indent = -1) const;
  // Linear in the input size (duplicate keys are found through a hash set).
  static absl::StatusOr<Json> Parse(absl::string_view text, int max_depth = 64);

 private:
  friend class JsonParser;
  void DumpTo(std::string* out, int indent, int level) const;
  Type type_ = Type::kNull;
  bool bool_ = false;
  double number_ = 0;
  std::string string_;
  std::vector<Json> items_;
  std::vector<std::pair<std::string, Json>> members_;
};

// A finite number, else null (JSON has no NaN or infinity).
Json NumberOrNull(double v);
// An array of NumberOrNull values.
Json NumberArray(const std::vector<double>& v);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_UTIL_JSON_H_
