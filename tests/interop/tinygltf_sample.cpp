// Load a glTF asset with tinygltf (Debian's libtinygltf-dev), sample its first animation at given times and
// print every named node's world matrix as JSON. tinygltf parses; it does not sample, so the interpolation
// (LINEAR lerp, rotation slerp as in the glTF 2.0 specification's appendix, STEP) is done here.
//
//   tinygltf_sample FILE.glb|FILE.gltf T0 [T1 ...]
//   -> {"times": [...], "nodes": {"name": [[16 numbers, row-major] per time], ...}, "meshes": {"name": mesh}}
//
// Build: g++ -std=c++17 -O2 tinygltf_sample.cpp $(pkg-config --cflags --libs tinygltf)
// (without TINYGLTF_IMPLEMENTATION: the implementation is in the shared library).
#include <tiny_gltf.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

using Mat = std::array<double, 16>;  // column-major, as glTF

static bool no_images(tinygltf::Image *, const int, std::string *, std::string *, int, int,
                      const unsigned char *, int, void *) {
  return true;  // the transforms need no pixels
}

static std::vector<float> floats(const tinygltf::Model &m, int index) {
  const tinygltf::Accessor &a = m.accessors.at(index);
  if (a.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT) throw std::runtime_error("accessor is not float");
  const tinygltf::BufferView &v = m.bufferViews.at(a.bufferView);
  const tinygltf::Buffer &b = m.buffers.at(v.buffer);
  const int n = tinygltf::GetNumComponentsInType(a.type);
  const size_t stride = v.byteStride ? v.byteStride : n * sizeof(float);
  std::vector<float> out(a.count * n);
  for (size_t i = 0; i < a.count; ++i)
    std::memcpy(&out[i * n], &b.data[v.byteOffset + a.byteOffset + i * stride], n * sizeof(float));
  return out;
}

static Mat trs(const std::array<double, 3> &t, const std::array<double, 4> &q, const std::array<double, 3> &s) {
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  const double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w),     2 * (x * z - y * w),
                       2 * (x * y - z * w),     1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
                       2 * (x * z + y * w),     2 * (y * z - x * w),     1 - 2 * (x * x + y * y)};
  Mat m{};
  for (int c = 0; c < 3; ++c)
    for (int k = 0; k < 3; ++k) m[c * 4 + k] = r[c * 3 + k] * s[c];
  m[12] = t[0], m[13] = t[1], m[14] = t[2], m[15] = 1;
  return m;
}

static Mat mul(const Mat &a, const Mat &b) {
  Mat m{};
  for (int c = 0; c < 4; ++c)
    for (int r = 0; r < 4; ++r) {
      double v = 0;
      for (int k = 0; k < 4; ++k) v += a[k * 4 + r] * b[c * 4 + k];
      m[c * 4 + r] = v;
    }
  return m;
}

struct Pose {
  std::array<double, 3> t{0, 0, 0}, s{1, 1, 1};
  std::array<double, 4> q{0, 0, 0, 1};
  bool has_matrix = false;
  Mat matrix{};
};

static void sample(const tinygltf::Model &m, const tinygltf::AnimationSampler &smp, double t, int n,
                   double *out) {
  const std::vector<float> in = floats(m, smp.input), val = floats(m, smp.output);
  const size_t keys = in.size();
  if (smp.interpolation == "CUBICSPLINE") throw std::runtime_error("CUBICSPLINE is not sampled here");
  if (t <= in[0] || keys == 1) {
    for (int k = 0; k < n; ++k) out[k] = val[k];
    return;
  }
  if (t >= in[keys - 1]) {
    for (int k = 0; k < n; ++k) out[k] = val[(keys - 1) * n + k];
    return;
  }
  size_t i = 0;
  while (in[i + 1] <= t) ++i;  // in[i] <= t < in[i+1]
  const float *a = &val[i * n], *b = &val[(i + 1) * n];
  if (smp.interpolation == "STEP") {
    for (int k = 0; k < n; ++k) out[k] = a[k];
    return;
  }
  const double u = (t - in[i]) / (in[i + 1] - in[i]);
  if (n == 4) {  // slerp: a = acos|d|, sign s = d/|d| (glTF 2.0, Appendix C)
    double d = 0;
    for (int k = 0; k < 4; ++k) d += double(a[k]) * b[k];
    const double s = d < 0 ? -1.0 : 1.0, ang = std::acos(std::fmin(1.0, std::fabs(d)));
    double wa = 1 - u, wb = s * u;
    if (ang > 1e-9) wa = std::sin(ang * (1 - u)) / std::sin(ang), wb = s * std::sin(ang * u) / std::sin(ang);
    double norm = 0;
    for (int k = 0; k < 4; ++k) out[k] = wa * a[k] + wb * b[k], norm += out[k] * out[k];
    for (int k = 0; k < 4; ++k) out[k] /= std::sqrt(norm);
    return;
  }
  for (int k = 0; k < n; ++k) out[k] = (1 - u) * a[k] + u * b[k];
}

int main(int argc, char **argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s FILE.glb|FILE.gltf T0 [T1 ...]\n", argv[0]);
    return 2;
  }
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(no_images, nullptr);
  std::string err, warn, file = argv[1];
  const bool glb = file.size() > 4 && file.substr(file.size() - 4) == ".glb";
  const bool ok = glb ? loader.LoadBinaryFromFile(&model, &err, &warn, file)
                      : loader.LoadASCIIFromFile(&model, &err, &warn, file);
  if (!ok) {
    std::fprintf(stderr, "%s: tinygltf cannot load it: %s\n", file.c_str(), err.c_str());
    return 1;
  }
  std::vector<double> times;
  for (int i = 2; i < argc; ++i) times.push_back(std::atof(argv[i]));

  const size_t nn = model.nodes.size();
  std::vector<int> parent(nn, -1);
  for (size_t i = 0; i < nn; ++i)
    for (int c : model.nodes[i].children) parent[c] = int(i);

  std::printf("{\"times\": [");
  for (size_t k = 0; k < times.size(); ++k) std::printf("%s%.17g", k ? ", " : "", times[k]);
  std::printf("], \"nodes\": {");
  std::vector<std::vector<Mat>> world(nn, std::vector<Mat>(times.size()));
  for (size_t k = 0; k < times.size(); ++k) {
    std::vector<Pose> pose(nn);
    for (size_t i = 0; i < nn; ++i) {
      const tinygltf::Node &n = model.nodes[i];
      Pose &p = pose[i];
      if (n.matrix.size() == 16) {
        p.has_matrix = true;
        for (int j = 0; j < 16; ++j) p.matrix[j] = n.matrix[j];
      }
      for (size_t j = 0; j < n.translation.size(); ++j) p.t[j] = n.translation[j];
      for (size_t j = 0; j < n.rotation.size(); ++j) p.q[j] = n.rotation[j];
      for (size_t j = 0; j < n.scale.size(); ++j) p.s[j] = n.scale[j];
    }
    if (!model.animations.empty()) {
      const tinygltf::Animation &anim = model.animations[0];
      for (const tinygltf::AnimationChannel &ch : anim.channels) {
        Pose &p = pose.at(ch.target_node);
        const tinygltf::AnimationSampler &smp = anim.samplers.at(ch.sampler);
        if (ch.target_path == "translation") sample(model, smp, times[k], 3, p.t.data());
        else if (ch.target_path == "rotation") sample(model, smp, times[k], 4, p.q.data());
        else if (ch.target_path == "scale") sample(model, smp, times[k], 3, p.s.data());
      }
    }
    std::vector<int> done(nn, 0);
    std::vector<Mat> local(nn);
    for (size_t i = 0; i < nn; ++i) local[i] = pose[i].has_matrix ? pose[i].matrix : trs(pose[i].t, pose[i].q, pose[i].s);
    for (size_t i = 0; i < nn; ++i) {  // parents before children: walk up to the root
      std::vector<int> chain;
      for (int j = int(i); j >= 0 && !done[j]; j = parent[j]) chain.push_back(j);
      for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
        const int j = *it;
        world[j][k] = parent[j] < 0 ? local[j] : mul(world[parent[j]][k], local[j]);
        done[j] = 1;
      }
    }
  }
  bool first = true;
  for (size_t i = 0; i < nn; ++i) {
    if (model.nodes[i].name.empty()) continue;
    std::printf("%s\"%s\": [", first ? "" : ", ", model.nodes[i].name.c_str());
    first = false;
    for (size_t k = 0; k < times.size(); ++k) {
      std::printf("%s[", k ? ", " : "");
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) std::printf("%s%.12g", r || c ? ", " : "", world[i][k][c * 4 + r]);
      std::printf("]");
    }
    std::printf("]");
  }
  std::printf("}, \"meshes\": {");
  first = true;
  for (size_t i = 0; i < nn; ++i) {
    if (model.nodes[i].mesh < 0) continue;
    std::printf("%s\"%s\": \"%s\"", first ? "" : ", ", model.nodes[i].name.c_str(),
                model.meshes[model.nodes[i].mesh].name.c_str());
    first = false;
  }
  std::printf("}}\n");
  return 0;
}
