// pinocchio_bench.cpp - generated C (modelgen) against Pinocchio's C++ library, one program,
// same run, same configurations. Driven by benchmarks/pinocchio_bench.py, which
// generates the C models, writes the models' data file and compiles this file with
// Pinocchio's compile definitions.
//
// The Pinocchio models are rebuilt here with addJoint / appendBodyToJoint from the joint
// types, placements, parents and inertias exported by Python's buildModelFromUrdf (the
// pip wheel has no urdfdom headers). Each generated descriptor is paired with one of them.
//
// usage: pinocchio_bench DATAFILE ITERATIONS REPEATS
// prints one JSON object per (model, function) on stdout.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/aba-derivatives.hpp>

extern "C" {
#include "mg_rigid_model.h"
extern const mg_rigid_model *const bench_models[];
extern const int bench_n_models;
}

namespace pin = pinocchio;
using Clock = std::chrono::steady_clock;

static pin::Model read_model(std::istream &in, std::string &name) {
    int nj = 0;
    std::string tag;
    in >> tag >> name >> nj;
    if (tag != "robot" || !in) throw std::runtime_error("bad data file: expected 'robot NAME N'");
    pin::Model model;
    for (int i = 0; i < nj; ++i) {
        std::string type, jname;
        int parent;
        Eigen::Vector3d axis, p, c;
        Eigen::Matrix3d R, I;
        double mass;
        in >> tag >> jname >> type >> axis[0] >> axis[1] >> axis[2] >> parent;
        for (int r = 0; r < 3; ++r)
            for (int k = 0; k < 3; ++k) in >> R(r, k);
        in >> p[0] >> p[1] >> p[2] >> mass >> c[0] >> c[1] >> c[2];
        for (int r = 0; r < 3; ++r)
            for (int k = 0; k < 3; ++k) in >> I(r, k);
        if (tag != "joint" || !in) throw std::runtime_error("bad data file: joint line");
        pin::SE3 placement(R, p);
        pin::JointIndex id;
        if (type == "JointModelRX")
            id = model.addJoint(parent, pin::JointModelRX(), placement, jname);
        else if (type == "JointModelRY")
            id = model.addJoint(parent, pin::JointModelRY(), placement, jname);
        else if (type == "JointModelRZ")
            id = model.addJoint(parent, pin::JointModelRZ(), placement, jname);
        else if (type == "JointModelRevoluteUnaligned")
            id = model.addJoint(parent, pin::JointModelRevoluteUnaligned(axis), placement, jname);
        else
            throw std::runtime_error("unsupported joint type " + type);
        model.appendBodyToJoint(id, pin::Inertia(mass, c, pin::Symmetric3(I)), pin::SE3::Identity());
    }
    return model;
}

static double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

int main(int argc, char **argv) {
    if (argc != 4) {
        std::fprintf(stderr, "usage: %s DATAFILE ITERATIONS REPEATS\n", argv[0]);
        return 2;
    }
    std::ifstream in(argv[1]);
    long iters = std::atol(argv[2]);
    int reps = std::atoi(argv[3]);
    const int NS = 1024;   // distinct configurations, cycled
    volatile double sink = 0;
    for (int k = 0; k < bench_n_models; ++k) {
        const mg_rigid_model *g = bench_models[k];
        std::string rname;
        pin::Model model = read_model(in, rname);
        pin::Data data(model);
        const int n = g->n;
        if (model.nv != n) throw std::runtime_error("dimension mismatch for " + rname);
        std::mt19937_64 rng(42 + k);
        std::uniform_real_distribution<double> U(-3.14159, 3.14159), V(-2.0, 2.0), A(-5.0, 5.0);
        std::vector<Eigen::VectorXd> qs(NS, Eigen::VectorXd(n)), vs(NS, Eigen::VectorXd(n)),
            as(NS, Eigen::VectorXd(n));
        for (int s = 0; s < NS; ++s)
            for (int i = 0; i < n; ++i) {
                qs[s][i] = U(rng); vs[s][i] = V(rng); as[s][i] = A(rng);
            }
        std::vector<mg_int> iw(g->sz_iw + 1);
        std::vector<double> w(g->sz_w + 1), M(n * n), tau(n);
        const double *arg[3];
        double *res[1];
        // agreement on every sample (also checks the rebuilt Pinocchio model)
        double eM = 0, eT = 0;
        for (int s = 0; s < NS; ++s) {
            arg[0] = qs[s].data(); res[0] = M.data();
            g->mass.eval(arg, res, iw.data(), w.data(), 0);
            pin::crba(model, data, qs[s]);
            data.M.triangularView<Eigen::StrictlyLower>() =
                data.M.transpose().triangularView<Eigen::StrictlyLower>();
            double sm = data.M.cwiseAbs().maxCoeff();
            for (int i = 0; i < n; ++i)
                for (int j = 0; j < n; ++j)
                    eM = std::max(eM, std::fabs(M[i + n * j] - data.M(i, j)) / sm);
            arg[0] = qs[s].data(); arg[1] = vs[s].data(); arg[2] = as[s].data(); res[0] = tau.data();
            g->id.eval(arg, res, iw.data(), w.data(), 0);
            pin::rnea(model, data, qs[s], vs[s], as[s]);
            double st = data.tau.cwiseAbs().maxCoeff();
            for (int i = 0; i < n; ++i) eT = std::max(eT, std::fabs(tau[i] - data.tau[i]) / st);
        }
        std::vector<double> tg_m, tp_m, tg_id, tp_id;
        for (int r = 0; r < reps; ++r) {
            auto t0 = Clock::now();
            for (long it = 0; it < iters; ++it) {
                arg[0] = qs[it & (NS - 1)].data(); res[0] = M.data();
                g->mass.eval(arg, res, iw.data(), w.data(), 0);
                sink = sink + M[n + 1];
            }
            auto t1 = Clock::now();
            for (long it = 0; it < iters; ++it) {
                pin::crba(model, data, qs[it & (NS - 1)]);
                sink = sink + data.M(1, 1);
            }
            auto t2 = Clock::now();
            for (long it = 0; it < iters; ++it) {
                const long s = it & (NS - 1);
                arg[0] = qs[s].data(); arg[1] = vs[s].data(); arg[2] = as[s].data();
                res[0] = tau.data();
                g->id.eval(arg, res, iw.data(), w.data(), 0);
                sink = sink + tau[0];
            }
            auto t3 = Clock::now();
            for (long it = 0; it < iters; ++it) {
                const long s = it & (NS - 1);
                pin::rnea(model, data, qs[s], vs[s], as[s]);
                sink = sink + data.tau[0];
            }
            auto t4 = Clock::now();
            auto ns = [&](Clock::time_point a, Clock::time_point b) {
                return std::chrono::duration<double, std::nano>(b - a).count() / iters;
            };
            tg_m.push_back(ns(t0, t1)); tp_m.push_back(ns(t1, t2));
            tg_id.push_back(ns(t2, t3)); tp_id.push_back(ns(t3, t4));
        }
        std::printf("{\"model\": \"%s\", \"robot\": \"%s\", \"n\": %d, \"what\": \"M\", "
                    "\"generated_ns\": %.2f, \"pinocchio_ns\": %.2f, \"max_rel_diff\": %.3g, "
                    "\"generated_all\": [", g->name, rname.c_str(), n, median(tg_m), median(tp_m), eM);
        for (int r = 0; r < reps; ++r) std::printf("%s%.2f", r ? ", " : "", tg_m[r]);
        std::printf("], \"pinocchio_all\": [");
        for (int r = 0; r < reps; ++r) std::printf("%s%.2f", r ? ", " : "", tp_m[r]);
        std::printf("]}\n");
        std::printf("{\"model\": \"%s\", \"robot\": \"%s\", \"n\": %d, \"what\": \"id\", "
                    "\"generated_ns\": %.2f, \"pinocchio_ns\": %.2f, \"max_rel_diff\": %.3g, "
                    "\"generated_all\": [", g->name, rname.c_str(), n, median(tg_id), median(tp_id), eT);
        for (int r = 0; r < reps; ++r) std::printf("%s%.2f", r ? ", " : "", tg_id[r]);
        std::printf("], \"pinocchio_all\": [");
        for (int r = 0; r < reps; ++r) std::printf("%s%.2f", r ? ", " : "", tp_id[r]);
        std::printf("]}\n");
        // forward dynamics: fd vs aba, fd_derivs vs computeABADerivatives (taus from rnea)
        std::vector<Eigen::VectorXd> ts(NS, Eigen::VectorXd(n));
        for (int s = 0; s < NS; ++s) ts[s] = pin::rnea(model, data, qs[s], vs[s], as[s]);
        std::vector<double> qdd(n), dq(n * n), dv(n * n), dt(n * n);
        double *res4[4] = {qdd.data(), dq.data(), dv.data(), dt.data()};
        double eA = 0, eD = 0;
        for (int s = 0; s < NS; ++s) {
            arg[0] = qs[s].data(); arg[1] = vs[s].data(); arg[2] = ts[s].data();
            g->fd_derivs.eval(arg, res4, iw.data(), w.data(), 0);
            pin::computeABADerivatives(model, data, qs[s], vs[s], ts[s]);
            data.Minv.triangularView<Eigen::StrictlyLower>() =
                data.Minv.transpose().triangularView<Eigen::StrictlyLower>();
            double sa = data.ddq.cwiseAbs().maxCoeff();
            for (int i = 0; i < n; ++i) eA = std::max(eA, std::fabs(qdd[i] - data.ddq[i]) / sa);
            const Eigen::MatrixXd R[3] = {data.ddq_dq, data.ddq_dv, data.Minv};
            const double *G[3] = {dq.data(), dv.data(), dt.data()};
            for (int k = 0; k < 3; ++k) {
                double sk = R[k].cwiseAbs().maxCoeff();
                for (int i = 0; i < n; ++i)
                    for (int j = 0; j < n; ++j)
                        eD = std::max(eD, std::fabs(G[k][i + n * j] - R[k](i, j)) / sk);
            }
        }
        std::vector<double> tg_f, tp_f, tg_d, tp_d;
        for (int r = 0; r < reps; ++r) {
            auto t0 = Clock::now();
            for (long it = 0; it < iters; ++it) {
                const long s = it & (NS - 1);
                arg[0] = qs[s].data(); arg[1] = vs[s].data(); arg[2] = ts[s].data();
                res[0] = qdd.data();
                g->fd.eval(arg, res, iw.data(), w.data(), 0);
                sink = sink + qdd[0];
            }
            auto t1 = Clock::now();
            for (long it = 0; it < iters; ++it) {
                const long s = it & (NS - 1);
                pin::aba(model, data, qs[s], vs[s], ts[s]);
                sink = sink + data.ddq[0];
            }
            auto t2 = Clock::now();
            for (long it = 0; it < iters; ++it) {
                const long s = it & (NS - 1);
                arg[0] = qs[s].data(); arg[1] = vs[s].data(); arg[2] = ts[s].data();
                g->fd_derivs.eval(arg, res4, iw.data(), w.data(), 0);
                sink = sink + dq[1];
            }
            auto t3 = Clock::now();
            for (long it = 0; it < iters; ++it) {
                const long s = it & (NS - 1);
                pin::computeABADerivatives(model, data, qs[s], vs[s], ts[s]);
                sink = sink + data.ddq_dq(1, 0);
            }
            auto t4 = Clock::now();
            auto ns = [&](Clock::time_point a, Clock::time_point b) {
                return std::chrono::duration<double, std::nano>(b - a).count() / iters;
            };
            tg_f.push_back(ns(t0, t1)); tp_f.push_back(ns(t1, t2));
            tg_d.push_back(ns(t2, t3)); tp_d.push_back(ns(t3, t4));
        }
        const char *whats[2] = {"fd", "fd_derivs"};
        std::vector<double> *tgs[2] = {&tg_f, &tg_d}, *tps[2] = {&tp_f, &tp_d};
        double errs[2] = {eA, eD};
        for (int k = 0; k < 2; ++k) {
            std::printf("{\"model\": \"%s\", \"robot\": \"%s\", \"n\": %d, \"what\": \"%s\", "
                        "\"generated_ns\": %.2f, \"pinocchio_ns\": %.2f, \"max_rel_diff\": %.3g, "
                        "\"generated_all\": [", g->name, rname.c_str(), n, whats[k], median(*tgs[k]),
                        median(*tps[k]), errs[k]);
            for (int r = 0; r < reps; ++r) std::printf("%s%.2f", r ? ", " : "", (*tgs[k])[r]);
            std::printf("], \"pinocchio_all\": [");
            for (int r = 0; r < reps; ++r) std::printf("%s%.2f", r ? ", " : "", (*tps[k])[r]);
            std::printf("]}\n");
        }
        std::fflush(stdout);
    }
    return sink == 12345.678 ? 3 : 0;
}
