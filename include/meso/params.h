// "NAME:key=value:key=value" specifications shared by mesh and texture generators (DESIGN section 15).
#pragma once
#include <glm/vec3.hpp>
#include <map>
#include <string>
#include <vector>

namespace meso {

// One parameter a generator accepts: its key, default (as text) and a one-line meaning for --help.
struct ParamInfo {
    std::string key, default_value, help;
};

// The range a generator's getter accepted for a key, as recorded by ParamRangeRecorder.
struct ParamRange {
    double lo = 0.0, hi = 0.0;
    enum class Kind { Number, Integer, Triple } kind = Kind::Number;
    std::string text() const;  // "[1, 8192], integer"
};

// While one is alive, the typed getters of Params record on this thread the range of every key they
// read: running a generator once under it documents its keys' ranges from the code that checks them.
class ParamRangeRecorder {
  public:
    ParamRangeRecorder();
    ~ParamRangeRecorder();
    ParamRangeRecorder(const ParamRangeRecorder&) = delete;
    ParamRangeRecorder& operator=(const ParamRangeRecorder&) = delete;
    std::map<std::string, ParamRange> ranges;
    // The keys with the ranges recorded for them.
    std::vector<struct ParamDoc> document(const std::vector<ParamInfo>& keys) const;

  private:
    ParamRangeRecorder* previous_;
};

// One key of a generator for listings (meso textures, meso meshes): ParamInfo and its range.
struct ParamDoc {
    ParamInfo info;
    std::string range;  // empty where the generator did not read the key with the sample spec
};

// A parsed specification. Generators read values with the typed getters; `check_keys` rejects keys the
// generator does not know, listing the valid ones. Values are validated (finite, in range) on read.
class Params {
  public:
    static Params parse(const std::string& spec);  // throws Error on a malformed spec
    const std::string& name() const { return name_; }
    const std::string& spec() const { return spec_; }
    bool has(const std::string& key) const { return values_.count(key) != 0; }

    void check_keys(const std::vector<ParamInfo>& known) const;
    double get_double(const std::string& key, double def, double lo, double hi) const;
    int get_int(const std::string& key, int def, int lo, int hi) const;
    glm::vec3 get_vec3(const std::string& key, glm::vec3 def, float lo, float hi) const;
    std::string get_string(const std::string& key) const;  // throws when absent

  private:
    std::string name_, spec_;
    std::map<std::string, std::string> values_;
};

// Parses "X,Y,Z" (exactly n finite numbers). `what` names the input in the error.
std::vector<double> parse_numbers(const std::string& text, size_t n, const std::string& what);

}  // namespace meso
