#include "meso/error.h"

namespace meso {

Error::Error(std::string input, std::string problem)
    : std::runtime_error(input.empty() ? problem : input + ": " + problem),
      input_(std::move(input)),
      problem_(std::move(problem)) {}

}  // namespace meso
