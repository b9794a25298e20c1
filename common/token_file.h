// The one loader of bearer tokens, for the server (--client-token-file, --worker-token-file),
// the worker (--token-file, GRANRHEO_WORKER_TOKEN, GRANRHEO_TOKEN) and the CLI (--token-file,
// GRANRHEO_TOKEN). A token travels in gRPC metadata, which carries printable ASCII only: a
// token with a newline, a control byte or a NUL inside is refused here, by a message that
// names its source and never shows its content.
#pragma once

#include <initializer_list>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace granrheo::common {

// Tokens shorter than this are accepted with a warning (`openssl rand -hex 32` makes 64).
inline constexpr size_t kMinTokenBytes = 16;
// A token file larger than this is not a token file.
inline constexpr size_t kMaxTokenFileBytes = 4096;

// A token that cannot be used. The message names the file or variable, never the token.
class TokenError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct LoadedToken {
  std::string token;  // empty only from an empty environment variable
  // Things to warn about, each one line for the program's log or stderr: a file that group
  // or others may read, a token shorter than kMinTokenBytes.
  std::vector<std::string> warnings;
};

// Empty when `token` is one or more printable ASCII characters other than the space ('!' to
// '~'), else why not, by kind and position ("a newline at byte 12"), without its content.
std::string token_problem(std::string_view token);

// Reads the token file `path`: its content with surrounding whitespace (the trailing newline
// of `openssl rand -hex 32 > file`) removed. Throws TokenError naming the file when it cannot
// be read, is larger than kMaxTokenFileBytes, holds no token or a token that fails
// token_problem().
LoadedToken load_token_file(const std::string& path);

// The token in the environment variable `variable` whose value is `value`, trimmed and
// checked as a file's; an empty value gives an empty token (no token given). Throws
// TokenError naming the variable.
LoadedToken token_from_environment(const std::string& variable, std::string_view value);

// A program's token, never from its command line (which `ps` shows): from the file `path`
// when it is not empty (load_token_file), else from the first of the environment `variables`
// that is set, even to nothing (token_from_environment); an empty token when none is.
LoadedToken load_token(const std::string& path, std::initializer_list<const char*> variables);

}  // namespace granrheo::common
