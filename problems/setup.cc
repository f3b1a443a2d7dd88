#include "problems/setup.h"

#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>

#include "factors/whitening.h"
#include "problems/csv.h"
#include "problems/output_file.h"
#include "yaml-cpp/depthguard.h"
#include "yaml-cpp/yaml.h"

namespace fgs {
namespace {

// Reads YAML nodes into numbers, vectors and matrices, turning every fault
// into a Status that names the file and line.
class Reader {
 public:
  explicit Reader(const std::string& path) : path_(path) {}

  static int Line(const YAML::Node& node) { return node.Mark().line + 1; }

  Status Error(const YAML::Node& node, const std::string& message) const {
    return Status::AtLine(path_, Line(node), message);
  }

  Status KnownKeys(const YAML::Node& map, const std::string& what,
                   const std::set<std::string>& keys) const {
    std::set<std::string> seen;
    for (const auto& kv : map) {
      const std::string key = kv.first.Scalar();
      if (!seen.insert(key).second) {
        return Error(kv.first, "key '" + key + "' appears twice in " + what);
      }
      if (keys.count(key) == 0) {
        std::string list;
        for (const auto& k : keys) list += (list.empty() ? "" : ", ") + k;
        return Error(kv.first, "unknown key '" + key + "' in " + what +
                                   " (expected one of: " + list + ")");
      }
    }
    return Status::Ok();
  }

  Status Map(const YAML::Node& node, const std::string& what) const {
    if (!node.IsMap()) return Error(node, what + " must be a map");
    return Status::Ok();
  }

  Status Number(const YAML::Node& node, const std::string& what,
                double* value) const {
    if (!node.IsScalar()) return Error(node, what + " must be a number");
    const std::string& text = node.Scalar();
    // Decimal numbers only (as in the CSV files); YAML's .inf and .nan and
    // numbers that overflow are named as not finite.
    if (ParseFiniteDouble(text, value)) return Status::Ok();
    std::string word;
    for (const char c : text) {
      if (word.empty() && (c == '+' || c == '-')) continue;
      word += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    const bool overflow = !text.empty() && end == text.c_str() + text.size() &&
                          !std::isfinite(v) && word != "nan";
    if (overflow || word == ".inf" || word == "inf" || word == "infinity" ||
        word == ".nan" || word == "nan") {
      return Error(node, what + ": '" + text + "' is not finite");
    }
    return Error(node, what + ": '" + text + "' is not a number");
  }

  // Noise magnitudes (variances, densities, loss scales, rates) must stay
  // well inside the double range: their squares, inverses and products with
  // time steps must neither overflow nor underflow.
  static constexpr double kMinMagnitude = 1e-100;
  static constexpr double kMaxMagnitude = 1e100;

  Status Positive(const YAML::Node& node, const std::string& what,
                  double* value) const {
    FGS_RETURN_IF_ERROR(Number(node, what, value));
    if (!(*value > 0.0)) return Error(node, what + " must be positive");
    if (!(*value >= kMinMagnitude && *value <= kMaxMagnitude)) {
      return Error(node, what + " must lie in [1e-100, 1e100]");
    }
    return Status::Ok();
  }

  // A list of numbers, or a single number for a vector of length 1.
  Status Vector(const YAML::Node& node, const std::string& what, int dim,
                Eigen::VectorXd* v) const {
    if (node.IsScalar() && dim == 1) {
      v->resize(1);
      return Number(node, what, &(*v)[0]);
    }
    if (!node.IsSequence()) return Error(node, what + " must be a list");
    if (dim >= 0 && static_cast<int>(node.size()) != dim) {
      return Error(node, what + " must have " + std::to_string(dim) +
                             " values, has " + std::to_string(node.size()));
    }
    v->resize(node.size());
    for (size_t i = 0; i < node.size(); ++i) {
      FGS_RETURN_IF_ERROR(Number(node[i], what, &(*v)[i]));
    }
    return Status::Ok();
  }

  // A dim x dim list of lists.
  Status Matrix(const YAML::Node& node, const std::string& what, int dim,
                Eigen::MatrixXd* m) const {
    if (!node.IsSequence() || static_cast<int>(node.size()) != dim) {
      return Error(node, what + " must be a " + std::to_string(dim) + "x" +
                             std::to_string(dim) + " list of lists");
    }
    m->resize(dim, dim);
    for (int i = 0; i < dim; ++i) {
      Eigen::VectorXd row;
      if (!node[i].IsSequence()) {
        return Error(node[i], what + " row " + std::to_string(i + 1) +
                                  " must be a list");
      }
      FGS_RETURN_IF_ERROR(
          Vector(node[i], what + " row " + std::to_string(i + 1), dim, &row));
      m->row(i) = row.transpose();
    }
    return Status::Ok();
  }

  Status Spd(const YAML::Node& node, const std::string& what,
             const Eigen::MatrixXd& m) const {
    Eigen::MatrixXd sqrt_info;
    if (!IsSymmetricPositiveDefinite(m) || !SqrtInformation(m, &sqrt_info) ||
        !sqrt_info.allFinite()) {
      return Error(node, what + " is not symmetric positive definite");
    }
    const Eigen::VectorXd d = m.diagonal();
    if (!(d.minCoeff() >= kMinMagnitude && d.maxCoeff() <= kMaxMagnitude)) {
      return Error(node, what + ": variances must lie in [1e-100, 1e100]");
    }
    return Status::Ok();
  }

  // A covariance from `cov_key` (a matrix) or `std_key` (standard
  // deviations); exactly one of the two. Returns false in *found if neither.
  Status Covariance(const YAML::Node& map, const std::string& what,
                    const std::string& cov_key, const std::string& std_key,
                    int dim, Eigen::MatrixXd* cov, bool* found,
                    bool* from_cov = nullptr) const {
    const YAML::Node c = map[cov_key];
    const YAML::Node s = map[std_key];
    *found = false;
    if (c && s) {
      return Error(
          s, what + ": give " + cov_key + " or " + std_key + ", not both");
    }
    if (c) {
      FGS_RETURN_IF_ERROR(Matrix(c, what + " " + cov_key, dim, cov));
      FGS_RETURN_IF_ERROR(Spd(c, what + " " + cov_key, *cov));
      *found = true;
      if (from_cov != nullptr) *from_cov = true;
    } else if (s) {
      Eigen::VectorXd sd;
      FGS_RETURN_IF_ERROR(Vector(s, what + " " + std_key, dim, &sd));
      for (int i = 0; i < dim; ++i) {
        if (!(sd[i] > 0.0)) {
          return Error(s, what + " " + std_key + " must be positive");
        }
        if (!(sd[i] >= 1e-50 && sd[i] <= 1e50)) {  // variances in kMin..kMax
          return Error(s, what + " " + std_key + " must lie in [1e-50, 1e50]");
        }
      }
      *cov = sd.cwiseAbs2().asDiagonal();
      FGS_RETURN_IF_ERROR(Spd(s, what + " " + std_key, *cov));
      *found = true;
      if (from_cov != nullptr) *from_cov = false;
    }
    return Status::Ok();
  }

 private:
  std::string path_;
};

Status ParseParameter(const Reader& rd, const YAML::Node& node,
                      const std::string& what, int dim, bool allow_walk,
                      ParameterSpec* p) {
  FGS_RETURN_IF_ERROR(rd.Map(node, what));
  FGS_RETURN_IF_ERROR(rd.KnownKeys(
      node, what,
      allow_walk ? std::set<std::string>{"model", "value", "cov", "prior_std",
                                         "q", "true_value"}
                 : std::set<std::string>{"model", "value", "cov", "prior_std",
                                         "true_value"}));
  p->line = Reader::Line(node);
  p->dim = dim;
  const YAML::Node model = node["model"];
  if (!model) return rd.Error(node, what + ": missing key 'model'");
  const std::string m = model.IsScalar() ? model.Scalar() : "";
  if (m == "none") {
    p->model = ParameterModel::kNone;
    return Status::Ok();
  } else if (m == "constant") {
    p->model = ParameterModel::kConstant;
  } else if (m == "random_walk" && allow_walk) {
    p->model = ParameterModel::kRandomWalk;
  } else {
    return rd.Error(model, what + " model must be " +
                               (allow_walk ? "none, constant or random_walk"
                                           : "none or constant") +
                               ", not '" + m + "'");
  }
  p->value = Eigen::VectorXd::Zero(dim);
  if (node["value"]) {
    FGS_RETURN_IF_ERROR(
        rd.Vector(node["value"], what + " value", dim, &p->value));
    p->has_value = true;
  }
  if (node["true_value"]) {
    FGS_RETURN_IF_ERROR(rd.Vector(node["true_value"], what + " true_value", dim,
                                  &p->true_value));
    p->has_true_value = true;
  }
  FGS_RETURN_IF_ERROR(rd.Covariance(node, what, "cov", "prior_std", dim,
                                    &p->prior_cov, &p->has_prior,
                                    &p->cov_given));
  if (p->model == ParameterModel::kRandomWalk) {
    const YAML::Node q = node["q"];
    if (!q) return rd.Error(node, what + ": random_walk needs q");
    if (q.IsScalar()) {
      double v;
      FGS_RETURN_IF_ERROR(rd.Positive(q, what + " q", &v));
      p->q = v * Eigen::MatrixXd::Identity(dim, dim);
    } else if (q.size() > 0 && q[0].IsSequence()) {
      FGS_RETURN_IF_ERROR(rd.Matrix(q, what + " q", dim, &p->q));
      FGS_RETURN_IF_ERROR(rd.Spd(q, what + " q", p->q));
    } else {
      Eigen::VectorXd d;
      FGS_RETURN_IF_ERROR(rd.Vector(q, what + " q", dim, &d));
      if (!(d.minCoeff() > 0.0))
        return rd.Error(q, what + " q must be positive");
      p->q = d.asDiagonal();
      FGS_RETURN_IF_ERROR(rd.Spd(q, what + " q", p->q));
    }
  } else if (node["q"]) {
    return rd.Error(node["q"], what + ": q is only for random_walk");
  }
  return Status::Ok();
}

Status ParseSensor(const Reader& rd, const std::string& name,
                   const YAML::Node& node, const MotionModelInfo& state,
                   SensorSpec* s) {
  const std::string what = "sensor '" + name + "'";
  FGS_RETURN_IF_ERROR(rd.Map(node, what));
  FGS_RETURN_IF_ERROR(rd.KnownKeys(node, what,
                                   {"type", "R", "std", "position", "bias",
                                    "scale", "loss", "gate", "rate"}));
  s->name = name;
  s->line = Reader::Line(node);
  const YAML::Node type = node["type"];
  if (!type) return rd.Error(node, what + ": missing key 'type'");
  if (!type.IsScalar()) return rd.Error(type, what + ": type must be a name");
  s->type = FindSensorType(type.Scalar());
  if (s->type == nullptr) {
    return rd.Error(type, what + ": unknown sensor type '" + type.Scalar() +
                              "' (known: " + SensorTypeNames() + ")");
  }
  if (!s->type->ValidFor(state)) {
    return rd.Error(type, what + ": type " + s->type->name +
                              " reads the heading or turn rate, which a " +
                              state.name + " state does not have");
  }
  const int dim = s->type->dim;
  bool found = false;
  FGS_RETURN_IF_ERROR(
      rd.Covariance(node, what, "R", "std", dim, &s->R, &found));
  if (!found) return rd.Error(node, what + ": missing noise (R or std)");
  if (node["position"]) {
    Eigen::VectorXd p;
    FGS_RETURN_IF_ERROR(rd.Vector(node["position"], what + " position", 2, &p));
    s->position = p;
  }
  if (node["bias"]) {
    FGS_RETURN_IF_ERROR(ParseParameter(rd, node["bias"], what + " bias", dim,
                                       /*allow_walk=*/true, &s->bias));
  }
  if (node["scale"]) {
    FGS_RETURN_IF_ERROR(ParseParameter(rd, node["scale"], what + " scale", 1,
                                       /*allow_walk=*/false, &s->scale));
    if (s->scale.enabled() && !s->type->allows_scale) {
      return rd.Error(node["scale"],
                      what + ": type " + s->type->name + " has no scale error");
    }
    if (s->scale.has_value && !(1.0 + s->scale.value[0] > 0.0)) {
      return rd.Error(node["scale"]["value"],
                      what + " scale: a value of " +
                          std::to_string(s->scale.value[0]) +
                          " makes 1 + k <= 0, an impossible scale");
    }
    if (s->scale.has_true_value && !(1.0 + s->scale.true_value[0] > 0.0)) {
      return rd.Error(node["scale"]["true_value"],
                      what + " scale: a true_value of " +
                          FormatDouble(s->scale.true_value[0]) +
                          " makes 1 + k <= 0, an impossible scale");
    }
  }
  if (node["loss"]) {
    const YAML::Node loss = node["loss"];
    FGS_RETURN_IF_ERROR(rd.Map(loss, what + " loss"));
    FGS_RETURN_IF_ERROR(rd.KnownKeys(loss, what + " loss", {"type", "scale"}));
    if (!loss["type"] || !loss["type"].IsScalar()) {
      return rd.Error(loss, what + " loss: missing key 'type'");
    }
    s->loss.type = loss["type"].Scalar();
    static const std::set<std::string> kLosses = {"none",    "huber",  "cauchy",
                                                  "soft_l1", "arctan", "tukey"};
    if (kLosses.count(s->loss.type) == 0) {
      return rd.Error(loss["type"],
                      what + " loss: unknown type '" + s->loss.type +
                          "' (known: none, huber, cauchy, soft_l1, arctan, "
                          "tukey)");
    }
    if (loss["scale"]) {
      FGS_RETURN_IF_ERROR(
          rd.Positive(loss["scale"], what + " loss scale", &s->loss.scale));
    }
  }
  if (node["rate"]) {
    FGS_RETURN_IF_ERROR(rd.Positive(node["rate"], what + " rate", &s->rate));
  }
  if (node["gate"]) {
    FGS_RETURN_IF_ERROR(rd.Number(node["gate"], what + " gate", &s->gate));
    if (!(s->gate > 0.0 && s->gate < 1.0)) {
      return rd.Error(node["gate"],
                      what + " gate must be a probability in (0, 1)");
    }
  }
  return Status::Ok();
}

Status ParseRoot(const Reader& rd, const YAML::Node& root, Setup* setup) {
  if (!root.IsMap()) return rd.Error(root, "the setup must be a YAML map");
  FGS_RETURN_IF_ERROR(
      rd.KnownKeys(root, "the setup",
                   {"state", "motion", "time_resolution", "prior", "sensors"}));
  const YAML::Node state = root["state"];
  if (!state) {
    return rd.Error(root, "missing key 'state' (" + MotionModelNames() + ")");
  }
  const std::string state_name = state.IsScalar() ? state.Scalar() : "";
  setup->motion = FindMotionModel(state_name);
  if (setup->motion == nullptr) {
    return rd.Error(state, "state must be one of " + MotionModelNames() +
                               ", not '" + state_name + "'");
  }
  const int n = setup->state_dim();

  const YAML::Node motion = root["motion"];
  if (!motion) return rd.Error(root, "missing key 'motion'");
  FGS_RETURN_IF_ERROR(rd.Map(motion, "motion"));
  const std::vector<std::string>& keys = setup->motion->noise_names;
  FGS_RETURN_IF_ERROR(
      rd.KnownKeys(motion, "motion (" + state_name + ")",
                   std::set<std::string>(keys.begin(), keys.end())));
  setup->motion_noise.assign(keys.size(), 0.0);
  for (size_t i = 0; i < keys.size(); ++i) {
    if (!motion[keys[i]]) {
      return rd.Error(motion, "motion: missing key '" + keys[i] + "'");
    }
    FGS_RETURN_IF_ERROR(rd.Positive(motion[keys[i]], "motion " + keys[i],
                                    &setup->motion_noise[i]));
  }
  if (root["time_resolution"]) {
    FGS_RETURN_IF_ERROR(rd.Positive(root["time_resolution"], "time_resolution",
                                    &setup->time_resolution));
    if (setup->time_resolution > 1.0) {
      return rd.Error(root["time_resolution"],
                      "time_resolution must be at most 1 s (rows closer than "
                      "it share a state)");
    }
  }

  const YAML::Node prior = root["prior"];
  if (!prior) return rd.Error(root, "missing key 'prior'");
  FGS_RETURN_IF_ERROR(rd.Map(prior, "prior"));
  FGS_RETURN_IF_ERROR(
      rd.KnownKeys(prior, "prior", {"t", "mean", "cov", "std"}));
  setup->prior_t = 0.0;
  if (prior["t"])
    FGS_RETURN_IF_ERROR(rd.Number(prior["t"], "prior t", &setup->prior_t));
  if (std::abs(setup->prior_t) > 1e11) {  // as for log times (log.cc)
    return rd.Error(prior["t"],
                    "prior t is beyond +-1e11 s (times are in seconds)");
  }
  if (!prior["mean"]) return rd.Error(prior, "prior: missing key 'mean'");
  FGS_RETURN_IF_ERROR(
      rd.Vector(prior["mean"], "prior mean", n, &setup->prior_mean));
  bool found = false;
  FGS_RETURN_IF_ERROR(rd.Covariance(prior, "prior", "cov", "std", n,
                                    &setup->prior_cov, &found));
  if (!found) return rd.Error(prior, "prior: missing cov or std");

  const YAML::Node sensors = root["sensors"];
  if (!sensors) return rd.Error(root, "missing key 'sensors'");
  if (!sensors.IsMap() || sensors.size() == 0) {
    return rd.Error(sensors, "sensors must be a non-empty map of name: {...}");
  }
  for (const auto& kv : sensors) {
    const std::string name = kv.first.Scalar();
    // Printable ASCII: a name is matched byte for byte in the logs, and
    // SetupToYaml must write it back unchanged (yaml-cpp rewrites bytes that
    // are not valid UTF-8).
    if (name.empty() || name.find_first_of(",\"") != std::string::npos ||
        std::any_of(name.begin(), name.end(), [](char c) {
          return static_cast<unsigned char>(c) <= 0x20 ||
                 static_cast<unsigned char>(c) >= 0x7f;
        })) {
      return rd.Error(kv.first, "sensor name '" + name +
                                    "' must be non-empty printable ASCII, "
                                    "without commas, quotes or spaces");
    }
    if (setup->FindSensor(name) >= 0) {
      return rd.Error(kv.first, "sensor '" + name + "' is defined twice");
    }
    SensorSpec s;
    FGS_RETURN_IF_ERROR(ParseSensor(rd, name, kv.second, *setup->motion, &s));
    setup->sensors.push_back(std::move(s));
  }
  return Status::Ok();
}

void EmitMatrix(YAML::Emitter& out, const Eigen::MatrixXd& m) {
  out << YAML::Flow << YAML::BeginSeq;
  for (int i = 0; i < m.rows(); ++i) {
    out << YAML::Flow << YAML::BeginSeq;
    for (int j = 0; j < m.cols(); ++j) out << m(i, j);
    out << YAML::EndSeq;
  }
  out << YAML::EndSeq;
}

void EmitVector(YAML::Emitter& out, const Eigen::VectorXd& v) {
  out << YAML::Flow << YAML::BeginSeq;
  for (int i = 0; i < v.size(); ++i) out << v[i];
  out << YAML::EndSeq;
}

void EmitParameter(YAML::Emitter& out, const char* key,
                   const ParameterSpec& p) {
  if (!p.enabled()) return;
  out << YAML::Key << key << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "model" << YAML::Value
      << (p.model == ParameterModel::kConstant ? "constant" : "random_walk");
  if (p.has_value) {
    out << YAML::Key << "value" << YAML::Value;
    EmitVector(out, p.value);
  }
  if (p.has_prior) {
    out << YAML::Key << (p.cov_given ? "cov" : "prior_std") << YAML::Value;
    if (p.cov_given) {
      EmitMatrix(out, p.prior_cov);
    } else {
      EmitVector(out, p.prior_cov.diagonal().cwiseSqrt());
    }
  }
  if (p.has_true_value) {
    out << YAML::Key << "true_value" << YAML::Value;
    EmitVector(out, p.true_value);
  }
  if (p.model == ParameterModel::kRandomWalk) {
    out << YAML::Key << "q" << YAML::Value;
    EmitMatrix(out, p.q);
  }
  out << YAML::EndMap;
}

}  // namespace

int Setup::FindSensor(const std::string& name) const {
  for (size_t i = 0; i < sensors.size(); ++i) {
    if (sensors[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

std::vector<std::string> Setup::SensorNames() const {
  std::vector<std::string> names;
  for (const SensorSpec& s : sensors) names.push_back(s.name);
  return names;
}

Status ParseSetup(const std::string& yaml_text, const std::string& path,
                  Setup* setup) {
  *setup = Setup();
  setup->path = path;
  Reader rd(path);
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::DeepRecursion& e) {
    // yaml-cpp says "bad file", at a mark past the nesting: say what it is.
    return Status::AtLine(path, 0,
                          "invalid YAML: nested more than " +
                              std::to_string(e.depth() - 1) + " levels deep");
  } catch (const YAML::Exception& e) {
    return Status::AtLine(path, e.mark.line + 1, "invalid YAML: " + e.msg);
  }
  if (!root || root.IsNull())
    return Status::AtLine(path, 0, "the setup is empty");
  try {
    return ParseRoot(rd, root, setup);
  } catch (const YAML::Exception& e) {
    return Status::AtLine(path, e.mark.line + 1, "invalid setup: " + e.msg);
  }
}

Status LoadSetup(const std::string& path, Setup* setup) {
  struct stat st;
  if (stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) {
    return Status::AtLine(path, 0, "cannot read: it is a directory");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return Status::AtLine(
        path, 0,
        std::string("cannot open the setup file: ") + std::strerror(errno));
  }
  // Read at most 16 MiB (a setup is a few kB; /dev/zero is not a setup).
  constexpr size_t kMaxSize = 16 << 20;
  // In chunks, so that a small file costs no 16 MiB buffer.
  std::string text;
  char chunk[1 << 16];
  while (text.size() <= kMaxSize &&
         in.read(chunk, sizeof(chunk)).gcount() > 0) {
    text.append(chunk, static_cast<size_t>(in.gcount()));
  }
  if (text.size() > kMaxSize) {
    return Status::AtLine(path, 0, "the setup is larger than 16 MiB");
  }
  if (text.find('\0') != std::string::npos) {
    return Status::AtLine(path, 0, "not a text file (it contains NUL bytes)");
  }
  return ParseSetup(text, path, setup);
}

std::string SetupToYaml(const Setup& setup) {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap;
  out << YAML::Key << "state" << YAML::Value << setup.motion->name;
  out << YAML::Key << "motion" << YAML::Value << YAML::Flow << YAML::BeginMap;
  for (size_t i = 0; i < setup.motion_noise.size(); ++i) {
    out << YAML::Key << setup.motion->noise_names[i] << YAML::Value
        << setup.motion_noise[i];
  }
  out << YAML::EndMap;
  if (setup.time_resolution != kDefaultTimeResolution) {
    out << YAML::Key << "time_resolution" << YAML::Value
        << setup.time_resolution;
  }
  out << YAML::Key << "prior" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "t" << YAML::Value << setup.prior_t;
  out << YAML::Key << "mean" << YAML::Value;
  EmitVector(out, setup.prior_mean);
  out << YAML::Key << "cov" << YAML::Value;
  EmitMatrix(out, setup.prior_cov);
  out << YAML::EndMap;
  out << YAML::Key << "sensors" << YAML::Value << YAML::BeginMap;
  for (const SensorSpec& s : setup.sensors) {
    out << YAML::Key << s.name << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "type" << YAML::Value << s.type->name;
    if (s.position != Eigen::Vector2d::Zero()) {
      out << YAML::Key << "position" << YAML::Value;
      EmitVector(out, s.position);
    }
    out << YAML::Key << "R" << YAML::Value;
    EmitMatrix(out, s.R);
    EmitParameter(out, "bias", s.bias);
    EmitParameter(out, "scale", s.scale);
    if (s.loss.type != "none") {
      out << YAML::Key << "loss" << YAML::Value << YAML::Flow << YAML::BeginMap
          << YAML::Key << "type" << YAML::Value << s.loss.type << YAML::Key
          << "scale" << YAML::Value << s.loss.scale << YAML::EndMap;
    }
    if (s.gate > 0.0) out << YAML::Key << "gate" << YAML::Value << s.gate;
    if (s.rate != 1.0) out << YAML::Key << "rate" << YAML::Value << s.rate;
    out << YAML::EndMap;
  }
  out << YAML::EndMap;
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

}  // namespace fgs
