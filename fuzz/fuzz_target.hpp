#pragma once
// One fuzz target = one parser fed arbitrary bytes. Each target file uses
// DEPTRACK_FUZZ_TARGET(name) { ... } and returns nothing; the body calls a
// text entry point. An InputError (ConfigError included) is the correct
// answer to bad input and is swallowed here; any other exception, a crash, a
// hang or a sanitizer report is a finding.
//
// Built two ways (fuzz/CMakeLists.txt and tests/CMakeLists.txt):
// - with DEPTRACK_FUZZ_LIBFUZZER defined, the macro defines libFuzzer's
//   LLVMFuzzerTestOneInput (one executable per target, clang);
// - without it, the body becomes deptrack_fuzz_<name> and registers itself in
//   a table, so one ordinary executable (the regression test, any compiler)
//   can replay every target's corpus.

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "deptrack/core/error.hpp"

namespace deptrack::fuzz {

using Body = void (*)(const std::string& text);

// An invariant of a parser's result that failed (a finding).
class InvariantViolation : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

#define DEPTRACK_FUZZ_CHECK(cond)                                                        \
  do {                                                                                   \
    if (!(cond))                                                                         \
      throw ::deptrack::fuzz::InvariantViolation(std::string(__FILE__) + ":" +           \
                                                 std::to_string(__LINE__) + ": " #cond); \
  } while (0)

inline int RunBody(Body body, const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    body(text);
  } catch (const InputError&) {
    // The documented answer to bad input.
  }
  return 0;
}

struct Target {
  const char* name;
  int (*run)(const std::uint8_t* data, std::size_t size);
};

#ifndef DEPTRACK_FUZZ_LIBFUZZER
// Every target linked into this executable (regression test).
inline std::vector<Target>& Registry() {
  static std::vector<Target> targets;
  return targets;
}
struct Registrar {
  explicit Registrar(Target t) { Registry().push_back(t); }
};
#endif

}  // namespace deptrack::fuzz

#ifdef DEPTRACK_FUZZ_LIBFUZZER
#define DEPTRACK_FUZZ_TARGET(name)                                                    \
  static void DeptrackFuzzBody_##name(const std::string& text);                       \
  extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) { \
    return ::deptrack::fuzz::RunBody(&DeptrackFuzzBody_##name, data, size);           \
  }                                                                                   \
  static void DeptrackFuzzBody_##name(const std::string& text)
#else
#define DEPTRACK_FUZZ_TARGET(name)                                          \
  static void DeptrackFuzzBody_##name(const std::string& text);             \
  int deptrack_fuzz_##name(const std::uint8_t* data, std::size_t size) {    \
    return ::deptrack::fuzz::RunBody(&DeptrackFuzzBody_##name, data, size); \
  }                                                                         \
  static const ::deptrack::fuzz::Registrar kDeptrackFuzzRegistrar_##name{   \
      {#name, &deptrack_fuzz_##name}};                                      \
  static void DeptrackFuzzBody_##name(const std::string& text)
#endif
