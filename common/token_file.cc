#include "common/token_file.h"

#include <sys/stat.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>

#include "common/text.h"

namespace granrheo::common {

namespace {

std::string byte_kind(unsigned char byte) {
  switch (byte) {
    case '\0':
      return "a NUL byte";
    case '\n':
      return "a newline";
    case '\r':
      return "a carriage return";
    case ' ':
      return "a space";
    default:
      return byte < 0x80 ? "a control byte" : "a non-ASCII byte";
  }
}

// The token of `text` from `source` ("token file F", "GRANRHEO_TOKEN"), checked.
LoadedToken checked(std::string_view text, const std::string& source) {
  LoadedToken loaded;
  loaded.token = std::string(trim_whitespace(text));
  if (loaded.token.empty()) return loaded;
  if (const std::string problem = token_problem(loaded.token); !problem.empty()) {
    throw TokenError(source + ": " + problem +
                     " (a token is one line of printable ASCII, '!' to '~'; the content is "
                     "not shown)");
  }
  if (loaded.token.size() < kMinTokenBytes) {
    loaded.warnings.push_back(source + " holds a token shorter than " +
                              std::to_string(kMinTokenBytes) +
                              " bytes: make one with `openssl rand -hex 32`");
  }
  return loaded;
}

}  // namespace

std::string token_problem(std::string_view token) {
  if (token.empty()) return "holds no token";
  for (size_t i = 0; i < token.size(); ++i) {
    const auto byte = static_cast<unsigned char>(token[i]);
    if (byte < '!' || byte > '~') {
      return "holds " + byte_kind(byte) + " at byte " + std::to_string(i + 1) + " of " +
             std::to_string(token.size());
    }
  }
  return {};
}

LoadedToken load_token_file(const std::string& path) {
  const std::string source = "token file " + path;
  std::ifstream file(path, std::ios::binary);
  if (!file) throw TokenError("cannot read " + source);
  std::string content(kMaxTokenFileBytes + 1, '\0');
  file.read(content.data(), static_cast<std::streamsize>(content.size()));
  if (file.bad()) throw TokenError("cannot read " + source);
  content.resize(static_cast<size_t>(file.gcount()));
  if (content.size() > kMaxTokenFileBytes) {
    throw TokenError(source + " is larger than " + std::to_string(kMaxTokenFileBytes) +
                     " bytes: it should hold one token");
  }
  LoadedToken loaded = checked(content, source);
  if (loaded.token.empty()) throw TokenError(source + " holds no token");
  struct stat status;
  if (stat(path.c_str(), &status) == 0 && (status.st_mode & (S_IRWXG | S_IRWXO)) != 0) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(status.st_mode & 07777));
    loaded.warnings.insert(loaded.warnings.begin(), source + " is open to group or others (mode " +
                                                        mode + "): chmod 600 " + path);
  }
  return loaded;
}

LoadedToken token_from_environment(const std::string& variable, std::string_view value) {
  return checked(value, variable);
}

LoadedToken load_token(const std::string& path, std::initializer_list<const char*> variables) {
  if (!path.empty()) return load_token_file(path);
  for (const char* variable : variables) {
    if (const char* value = std::getenv(variable)) return token_from_environment(variable, value);
  }
  return {};
}

}  // namespace granrheo::common
