#include "common/text.h"

#include <charconv>
#include <cstdio>

namespace granrheo::common {

namespace {

bool is_id_character(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' ||
         c == '_' || c == ':' || c == '@' || c == '-';
}

// The code point starting at text[at] and its length in bytes; nullopt for a byte sequence
// that is not UTF-8 (overlong forms, surrogates and values above U+10FFFF included).
struct CodePoint {
  char32_t value;
  size_t bytes;
};

std::optional<CodePoint> decode(std::string_view text, size_t at) {
  const auto byte = [&](size_t i) { return static_cast<unsigned char>(text[at + i]); };
  const unsigned char lead = byte(0);
  if (lead < 0x80) return CodePoint{lead, 1};
  size_t length;
  char32_t value;
  char32_t minimum;
  if ((lead & 0xE0) == 0xC0) {
    length = 2, value = lead & 0x1F, minimum = 0x80;
  } else if ((lead & 0xF0) == 0xE0) {
    length = 3, value = lead & 0x0F, minimum = 0x800;
  } else if ((lead & 0xF8) == 0xF0) {
    length = 4, value = lead & 0x07, minimum = 0x10000;
  } else {
    return std::nullopt;
  }
  if (at + length > text.size()) return std::nullopt;
  for (size_t i = 1; i < length; ++i) {
    if ((byte(i) & 0xC0) != 0x80) return std::nullopt;
    value = (value << 6) | (byte(i) & 0x3F);
  }
  if (value < minimum || value > 0x10FFFF || (value >= 0xD800 && value <= 0xDFFF)) {
    return std::nullopt;
  }
  return CodePoint{value, length};
}

bool is_control(char32_t value) {
  return value < 0x20 || value == 0x7F || (value >= 0x80 && value <= 0x9F);
}

std::string hex_escape(const char* format, unsigned value) {
  char text[8];
  std::snprintf(text, sizeof text, format, value);
  return text;
}

}  // namespace

std::string_view trim_whitespace(std::string_view text) {
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string_view::npos) return {};
  const auto last = text.find_last_not_of(" \t\r\n");
  return text.substr(first, last - first + 1);
}

std::string id_problem(std::string_view id) {
  if (id.empty()) return "is required";
  if (id.size() > kMaxIdLength) {
    return "at most " + std::to_string(kMaxIdLength) + " characters, got " +
           std::to_string(id.size());
  }
  for (size_t i = 0; i < id.size(); ++i) {
    if (!is_id_character(id[i])) {
      return "character " + std::to_string(i + 1) + " is not one of " + std::string(kIdCharacters);
    }
  }
  return {};
}

std::optional<size_t> utf8_length(std::string_view text) {
  size_t characters = 0;
  for (size_t at = 0; at < text.size(); ++characters) {
    const auto point = decode(text, at);
    if (!point) return std::nullopt;
    at += point->bytes;
  }
  return characters;
}

std::string text_problem(std::string_view text, size_t max_characters) {
  size_t characters = 0;
  for (size_t at = 0; at < text.size(); ++characters) {
    const auto point = decode(text, at);
    if (!point) return "is not UTF-8 (byte " + std::to_string(at + 1) + ")";
    if (is_control(point->value)) {
      return "character " + std::to_string(characters + 1) + " is a control character (" +
             hex_escape("U+%04X", static_cast<unsigned>(point->value)) + ")";
    }
    at += point->bytes;
  }
  if (characters > max_characters) {
    return "at most " + std::to_string(max_characters) + " characters, got " +
           std::to_string(characters);
  }
  return {};
}

std::string escape_text(std::string_view text) {
  std::string escaped;
  escaped.reserve(text.size());
  for (size_t at = 0; at < text.size();) {
    const auto point = decode(text, at);
    if (!point) {
      escaped += hex_escape("\\x%02x", static_cast<unsigned char>(text[at]));
      ++at;
      continue;
    }
    const char32_t value = point->value;
    if (value == '\\') {
      escaped += "\\\\";
    } else if (value == '\n') {
      escaped += "\\n";
    } else if (value == '\r') {
      escaped += "\\r";
    } else if (value == '\t') {
      escaped += "\\t";
    } else if (value < 0x20 || value == 0x7F) {
      escaped += hex_escape("\\x%02x", static_cast<unsigned>(value));
    } else if (value >= 0x80 && value <= 0x9F) {
      escaped += hex_escape("\\u%04x", static_cast<unsigned>(value));
    } else {
      escaped.append(text.substr(at, point->bytes));
    }
    at += point->bytes;
  }
  return escaped;
}

std::string shortest_round_trip(double value) {
  char buffer[32];
  auto [ptr, ec] = std::to_chars(buffer, buffer + sizeof buffer, value);
  return ec == std::errc() ? std::string(buffer, ptr) : std::string("nan");
}

}  // namespace granrheo::common
