// Byte-exact binary (de)serialisation for checkpoints. Every serialisable type has one
// `visit(archive)` member listing its fields, used by both the Writer and the Reader, so the
// two can never disagree about the layout. Values are written in the machine's native byte
// order: a checkpoint resumes on workers of the same build (SPEC.md "Determinism"). Types
// that cannot have a member (the public result structs) get a free `visit_fields(archive, value)`
// found by argument-dependent lookup.
#pragma once

#include <cstdint>
#include <cstring>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "granrheo/engine/errors.h"

namespace granrheo::engine::detail {

class Writer {
 public:
  template <class T>
  void operator()(const T& value) {
    if constexpr (std::is_arithmetic_v<T> || std::is_enum_v<T>) {
      bytes_.append(reinterpret_cast<const char*>(&value), sizeof value);
    } else if constexpr (requires(T & v, Writer & w) { v.visit(w); }) {
      const_cast<T&>(value).visit(*this);
    } else {
      visit_fields(*this, const_cast<T&>(value));
    }
  }
  template <class T>
  void operator()(const std::vector<T>& values) {
    (*this)(static_cast<uint64_t>(values.size()));
    if constexpr (std::is_arithmetic_v<T>) {
      if (!values.empty()) {
        bytes_.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
      }
    } else {
      for (const T& value : values) (*this)(value);
    }
  }
  template <class T>
  void operator()(const std::optional<T>& value) {
    (*this)(static_cast<uint8_t>(value.has_value()));
    if (value) (*this)(*value);
  }
  std::string& bytes() { return bytes_; }

 private:
  std::string bytes_;
};

class Reader {
 public:
  explicit Reader(std::string_view bytes) : bytes_(bytes) {}

  template <class T>
  void operator()(T& value) {
    if constexpr (std::is_arithmetic_v<T> || std::is_enum_v<T>) {
      take(&value, sizeof value);
    } else if constexpr (requires(T & v, Reader & r) { v.visit(r); }) {
      value.visit(*this);
    } else {
      visit_fields(*this, value);
    }
  }
  template <class T>
  void operator()(std::vector<T>& values) {
    uint64_t size = 0;
    (*this)(size);
    // Refuse sizes the remaining bytes cannot hold before allocating anything.
    if (size > bytes_.size() - position_) fail("vector length past the end of the data");
    values.resize(size);
    if constexpr (std::is_arithmetic_v<T>) {
      take(values.data(), size * sizeof(T));
    } else {
      for (T& value : values) (*this)(value);
    }
  }
  template <class T>
  void operator()(std::optional<T>& value) {
    uint8_t present = 0;
    (*this)(present);
    if (present) {
      T inner{};
      (*this)(inner);
      value = inner;
    } else {
      value.reset();
    }
  }
  bool at_end() const { return position_ == bytes_.size(); }

 private:
  void take(void* out, size_t size) {
    if (size == 0) return;  // an empty vector's data() may be null
    if (size > bytes_.size() - position_) fail("truncated");
    std::memcpy(out, bytes_.data() + position_, size);
    position_ += size;
  }
  [[noreturn]] static void fail(const char* what) {
    throw EngineError(ErrorCode::kBadCheckpoint, std::string("checkpoint is corrupt: ") + what);
  }
  std::string_view bytes_;
  size_t position_ = 0;
};

}  // namespace granrheo::engine::detail
