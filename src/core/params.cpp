#include "meso/params.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <sstream>

#include "meso/error.h"

namespace meso {

namespace {

double to_double(const std::string& text, const std::string& what) {
    const char* begin = text.c_str();
    char* end = nullptr;
    errno = 0;
    double v = std::strtod(begin, &end);
    if (text.empty() || end != begin + text.size() || errno == ERANGE)
        throw Error(what, "'" + text + "' is not a number");
    if (!std::isfinite(v)) throw Error(what, "'" + text + "' is not a finite number");
    return v;
}

std::string range_text(double lo, double hi) {
    std::ostringstream s;
    s << "[" << lo << ", " << hi << "]";
    return s.str();
}

}  // namespace

std::vector<double> parse_numbers(const std::string& text, size_t n, const std::string& what) {
    std::vector<double> out;
    std::string item;
    std::istringstream in(text);
    while (std::getline(in, item, ',')) out.push_back(to_double(item, what));
    if (!text.empty() && text.back() == ',') out.push_back(to_double("", what));
    if (out.size() != n)
        throw Error(what, "expected " + std::to_string(n) + " comma-separated numbers, got '" + text + "'");
    return out;
}

Params Params::parse(const std::string& spec) {
    Params p;
    p.spec_ = spec;
    std::istringstream in(spec);
    std::string part;
    bool first = true;
    while (std::getline(in, part, ':')) {
        if (first) {
            p.name_ = part;
            first = false;
            continue;
        }
        auto eq = part.find('=');
        if (eq == std::string::npos || eq == 0)
            throw Error(spec, "expected key=value after ':', got '" + part + "'");
        std::string key = part.substr(0, eq);
        if (p.values_.count(key)) throw Error(spec, "key '" + key + "' given twice");
        p.values_[key] = part.substr(eq + 1);
        if (key == "mesh") {
            // A mesh spec is itself NAME:key=value...: it takes the rest of the spec (so it goes last).
            std::string rest;
            if (std::getline(in, rest, '\0')) p.values_[key] += ":" + rest;
            break;
        }
    }
    if (p.name_.empty()) throw Error(spec.empty() ? "(empty)" : spec, "missing generator name");
    return p;
}

void Params::check_keys(const std::vector<ParamInfo>& known) const {
    for (const auto& [key, value] : values_) {
        bool ok = false;
        for (const auto& k : known) ok = ok || k.key == key;
        if (!ok) {
            std::string list;
            for (const auto& k : known) list += (list.empty() ? "" : ", ") + k.key;
            throw Error(spec_, "unknown key '" + key + "' for '" + name_ + "' (valid: " + list + ")");
        }
    }
}

namespace {
thread_local ParamRangeRecorder* g_recorder = nullptr;
void record(const std::string& key, double lo, double hi, ParamRange::Kind kind) {
    if (g_recorder) g_recorder->ranges[key] = {lo, hi, kind};
}
}  // namespace

ParamRangeRecorder::ParamRangeRecorder() : previous_(g_recorder) {
    g_recorder = this;
}
ParamRangeRecorder::~ParamRangeRecorder() {
    g_recorder = previous_;
}

std::vector<ParamDoc> ParamRangeRecorder::document(const std::vector<ParamInfo>& keys) const {
    std::vector<ParamDoc> docs;
    for (const auto& k : keys) {
        auto it = ranges.find(k.key);
        docs.push_back({k, it == ranges.end() ? "" : it->second.text()});
    }
    return docs;
}

std::string ParamRange::text() const {
    std::string out = range_text(lo, hi);
    if (kind == Kind::Integer) out += ", integer";
    if (kind == Kind::Triple) out += ", each of 3";
    return out;
}

double Params::get_double(const std::string& key, double def, double lo, double hi) const {
    record(key, lo, hi, ParamRange::Kind::Number);
    auto it = values_.find(key);
    if (it == values_.end()) return def;
    double v = to_double(it->second, spec_ + ": " + key);
    if (v < lo || v > hi) throw Error(spec_, key + "=" + it->second + " is outside " + range_text(lo, hi));
    return v;
}

int Params::get_int(const std::string& key, int def, int lo, int hi) const {
    record(key, lo, hi, ParamRange::Kind::Integer);
    auto it = values_.find(key);
    if (it == values_.end()) return def;
    double v = to_double(it->second, spec_ + ": " + key);
    if (v != std::floor(v)) throw Error(spec_, key + "=" + it->second + " is not an integer");
    if (v < lo || v > hi) throw Error(spec_, key + "=" + it->second + " is outside " + range_text(lo, hi));
    return static_cast<int>(v);
}

std::string Params::get_string(const std::string& key) const {
    auto it = values_.find(key);
    if (it == values_.end()) throw Error(spec_, "missing key '" + key + "'");
    return it->second;
}

glm::vec3 Params::get_vec3(const std::string& key, glm::vec3 def, float lo, float hi) const {
    record(key, lo, hi, ParamRange::Kind::Triple);
    auto it = values_.find(key);
    if (it == values_.end()) return def;
    auto v = parse_numbers(it->second, 3, spec_ + ": " + key);
    for (double x : v)
        if (x < lo || x > hi)
            throw Error(spec_, key + "=" + it->second + " is outside " + range_text(lo, hi));
    return glm::vec3(float(v[0]), float(v[1]), float(v[2]));
}

}  // namespace meso
