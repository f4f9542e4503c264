// meso::Error: how library code reports bad input. Library code never prints or exits; the command
// line tool and the viewer catch this and decide what to do.
#pragma once
#include <stdexcept>
#include <string>

namespace meso {

class Error : public std::runtime_error {
  public:
    // `input` names what was wrong (a file path, "--width", "texture fur", "shell"); `problem` says how.
    Error(std::string input, std::string problem);
    const std::string& input() const { return input_; }
    const std::string& problem() const { return problem_; }

  private:
    std::string input_, problem_;
};

}  // namespace meso
