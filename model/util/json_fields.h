// A config's JSON fields, declared once for both directions. A config writes one function
// template over a field visitor and its own (const or not) type:
//
//   template <typename F, typename C>  // C = Config or const Config
//   void Fields(F& f, C& c) {
//     f.Int("hidden", &c.hidden);
//     f.Number("learning_rate", &c.learning_rate);
//     f.Int("preroll", &c.preroll, /*write=*/c.preroll > 0);  // omitted from the JSON when 0
//   }
//   ToJson:   JsonWriter w; Fields(w, *this); return w.Take();
//   FromJson: JsonFields f(j, "config"); Fields(f, c); if (auto s = f.Finish(); !s.ok()) ...
//
// JsonFields reads: a missing field keeps the struct's default; a field of the wrong type or an
// unknown field is an error (Finish). JsonWriter writes the fields in declaration order, so the
// text of a config is fixed by its declaration.
#ifndef MIXMATCH_MODEL_UTIL_JSON_FIELDS_H_
#define MIXMATCH_MODEL_UTIL_JSON_FIELDS_H_

#include <cmath>
#include <cstdint>
#include <limits>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "model/util/json.h"

namespace mixmatch {

class JsonFields {
 public:
  JsonFields(const Json& j, std::string what) : j_(j), what_(std::move(what)) {
    if (!j.is_object()) Fail("", "must be a JSON object");
  }

  void Int(const char* key, int* v, bool /*write*/ = true) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    if (!IsInt(*f)) return Fail(key, "must be an integer");
    *v = static_cast<int>(f->as_number());
  }
  void Uint64(const char* key, uint64_t* v, bool /*write*/ = true) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    // 2^64 is exact in double; anything from there on does not convert (undefined behaviour).
    if (!f->is_number() || f->as_number() < 0 || f->as_number() >= 18446744073709551616.0 ||
        f->as_number() != std::floor(f->as_number())) {
      return Fail(key, "must be a non-negative integer");
    }
    *v = static_cast<uint64_t>(f->as_number());
  }
  template <typename F>
  void Number(const char* key, F* v, bool /*write*/ = true) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    if (!f->is_number()) return Fail(key, "must be a number");
    *v = static_cast<F>(f->as_number());
  }
  void Bool(const char* key, bool* v, bool /*write*/ = true) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    if (!f->is_bool()) return Fail(key, "must be true or false");
    *v = f->as_bool();
  }
  void String(const char* key, std::string* v, bool /*write*/ = true) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    if (!f->is_string()) return Fail(key, "must be a string");
    *v = f->as_string();
  }
  void Ints(const char* key, std::vector<int>* v, bool /*write*/ = true) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    if (!ReadInts(*f, v)) Fail(key, "must be an array of integers");
  }
  void Floats(const char* key, std::vector<float>* v, bool /*write*/ = true) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    if (!f->is_array()) return Fail(key, "must be an array of numbers");
    v->clear();
    for (const Json& x : f->items()) {
      if (!x.is_number()) return Fail(key, "must be an array of numbers");
      v->push_back(static_cast<float>(x.as_number()));
    }
  }
  void IntLists(const char* key, std::vector<std::vector<int>>* v, bool /*write*/ = true) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    if (!f->is_array()) return Fail(key, "must be an array of arrays of integers");
    v->clear();
    for (const Json& item : f->items()) {
      v->emplace_back();
      if (!ReadInts(item, &v->back())) return Fail(key, "must be an array of arrays of integers");
    }
  }
  // An enum written as its name: `name` gives it, `parse` reads it back (its error is the
  // field's, verbatim).
  template <typename E, typename Name, typename Parse>
  void Enum(const char* key, E* v, Name /*name*/, Parse parse) {
    const Json* f = Get(key);
    if (f == nullptr) return;
    if (!f->is_string()) return Fail(key, "must be a string");
    auto e = parse(f->as_string());
    if (!e.ok()) {
      if (status_.ok()) status_ = e.status();
      return;
    }
    *v = *e;
  }
  // A nested config: T::FromJson (its error verbatim).
  template <typename T>
  void Config(const char* key, T* v) {
    const Json* f = Object(key);
    if (f == nullptr) return;
    auto c = T::FromJson(*f);
    if (!c.ok()) {
      if (status_.ok()) status_ = c.status();
      return;
    }
    *v = *std::move(c);
  }
  // A nested object (nullptr when absent).
  const Json* Object(const char* key) {
    const Json* f = Get(key);
    if (f != nullptr && !f->is_object()) {
      Fail(key, "must be an object");
      return nullptr;
    }
    return f;
  }

  // The first error, or InvalidArgument for the first unknown field, or OK.
  absl::Status Finish() {
    if (!status_.ok()) return status_;
    if (j_.is_object()) {
      for (const auto& [k, v] : j_.members()) {
        if (!seen_.count(k)) {
          return absl::InvalidArgumentError(absl::StrCat(what_, ": unknown field '", k, "'"));
        }
      }
    }
    return absl::OkStatus();
  }

 private:
  const Json* Get(const char* key) {
    seen_.insert(key);
    return j_.find(key);
  }
  // An integral number in int's range (a larger one does not convert: undefined behaviour).
  static bool IsInt(const Json& x) {
    if (!x.is_number()) return false;
    const double d = x.as_number();
    return d == std::floor(d) && d >= std::numeric_limits<int>::min() &&
           d <= std::numeric_limits<int>::max();
  }
  static bool ReadInts(const Json& f, std::vector<int>* v) {
    if (!f.is_array()) return false;
    v->clear();
    for (const Json& x : f.items()) {
      if (!IsInt(x)) return false;
      v->push_back(static_cast<int>(x.as_number()));
    }
    return true;
  }
  void Fail(const std::string& key, const std::string& msg) {
    if (status_.ok()) {
      status_ =
          absl::InvalidArgumentError(absl::StrCat(what_, key.empty() ? "" : ".", key, " ", msg));
    }
  }
  const Json& j_;
  std::string what_;
  std::set<std::string> seen_;
  absl::Status status_;
};

// The writing side of JsonFields: the same calls, on const fields; `write` = false leaves a
// field out.
class JsonWriter {
 public:
  void Int(const char* key, const int* v, bool write = true) { Set(key, *v, write); }
  void Uint64(const char* key, const uint64_t* v, bool write = true) {
    Set(key, static_cast<int64_t>(*v), write);
  }
  template <typename F>
  void Number(const char* key, const F* v, bool write = true) {
    Set(key, static_cast<double>(*v), write);
  }
  void Bool(const char* key, const bool* v, bool write = true) { Set(key, *v, write); }
  void String(const char* key, const std::string* v, bool write = true) { Set(key, *v, write); }
  void Ints(const char* key, const std::vector<int>* v, bool write = true) {
    Json a = Json::Array();
    for (int x : *v) a.push_back(x);
    Set(key, std::move(a), write);
  }
  void Floats(const char* key, const std::vector<float>* v, bool write = true) {
    Json a = Json::Array();
    for (float x : *v) a.push_back(static_cast<double>(x));
    Set(key, std::move(a), write);
  }
  void IntLists(const char* key, const std::vector<std::vector<int>>* v, bool write = true) {
    Json a = Json::Array();
    for (const auto& list : *v) {
      Json b = Json::Array();
      for (int x : list) b.push_back(x);
      a.push_back(std::move(b));
    }
    Set(key, std::move(a), write);
  }
  template <typename E, typename Name, typename Parse>
  void Enum(const char* key, const E* v, Name name, Parse /*parse*/) {
    Set(key, std::string(name(*v)), true);
  }
  template <typename T>
  void Config(const char* key, const T* v) {
    Set(key, v->ToJson(), true);
  }

  Json Take() { return std::move(j_); }

 private:
  void Set(const char* key, Json v, bool write) {
    if (write) j_.set(key, std::move(v));
  }
  Json j_ = Json::Object();
};

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_UTIL_JSON_FIELDS_H_
