// SHA-256 digests (OpenSSL's libcrypto): checkpoint content hashes and token identities.
#ifndef MIXMATCH_MODEL_UTIL_SHA256_H_
#define MIXMATCH_MODEL_UTIL_SHA256_H_

#include <string>

#include "absl/strings/string_view.h"

namespace mixmatch {

// The digest of `bytes` as 64 lower-case hex digits.
std::string Sha256Hex(absl::string_view bytes);

}  // namespace mixmatch

#endif  // MIXMATCH_MODEL_UTIL_SHA256_H_
