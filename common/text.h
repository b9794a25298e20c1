// Rules for text that other people's programs send and that ends up in a log line or on a
// terminal: ids from a safe character set, names without control characters and counted in
// characters, and one escape for whatever is printed anyway (for example a name stored by an
// older server).
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

namespace granrheo::common {

// `text` without the spaces, tabs, carriage returns and newlines around it.
std::string_view trim_whitespace(std::string_view text);

// Ids (sweep, job, lease, worker): 1 to kMaxIdLength characters, each one of kIdCharacters.
inline constexpr size_t kMaxIdLength = 128;
inline constexpr std::string_view kIdCharacters = "A-Z a-z 0-9 . _ : @ -";

// Empty when `id` follows the id rule, else why not ("is required", "at most 128
// characters, got 300", "character 4 is not one of A-Z a-z 0-9 . _ : @ -"); the id's own
// bytes never appear in the reason.
std::string id_problem(std::string_view id);

// The number of characters (UTF-8 code points) of `text`; nullopt when it is not UTF-8.
std::optional<size_t> utf8_length(std::string_view text);

// Empty when `text` is UTF-8 without control characters (C0, DEL, C1) and at most
// `max_characters` characters long, else why not ("at most 200 characters, got 201",
// "character 3 is a control character (U+001B)", "is not UTF-8").
std::string text_problem(std::string_view text, size_t max_characters);

// `text` safe to print on a terminal or in one log line: control characters (C0, DEL, C1),
// bytes that are not UTF-8 and the backslash itself written as \n, \t, \r, \\ or \xNN (C1 as
// \u0080..\u009f), everything else kept, so printing it can neither start a new line nor
// send an escape sequence.
std::string escape_text(std::string_view text);

// The shortest text that reads back as the same double (std::to_chars), e.g. "3e-05", not
// "3.0000000000000001e-05"; "nan", "inf", "-inf" for those.
std::string shortest_round_trip(double value);

}  // namespace granrheo::common
