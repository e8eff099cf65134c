// pair_style nm/ljw: LAMMPS's nm/cut potential (same coefficients, same energy and force),
// evaluated without pow().  A LAMMPS plugin (`plugin load nm_ljw.so`), built by
// ljworkflow.native.build against the headers the lammps wheel ships.
//
//   E(r) = e0/(n-m) [ m (r0/r)^n - n (r0/r)^m ] - offset,   F/r = e0 n m/(n-m) [ (r0/r)^n - (r0/r)^m ] / r^2
//
//   pair_style nm/ljw  rc
//   pair_coeff i j     e0 r0 n m [rc]
//
// Why not pow(): nm/cut calls it four times per pair (4-8x the time of lj/cut here).  Here F/r and E
// are polynomials in t = r^2, of degree DEG on intervals whose width is a fixed fraction 2^-B
// of t: the interval index is the top bits of t's IEEE-754 representation (exponent and B
// mantissa bits), one shift, no division, no log.  The Taylor remainder of t^p on such an
// interval is |binom(p, DEG+1)| (2^-(B+1))^(DEG+1) relative to the term; B is chosen per type
// pair so that this stays below REL_TRUNC (round-off, ~1e-16, then dominates): the function
// is nm/cut's to round-off, not to a table tolerance.  The coefficients of one interval are
// contiguous (DEG+1 of them and the interval's centre: one 64-byte cache line).  The
// polynomial runs by Estrin's scheme, with FMA on CPUs that have it (target_clones).  Pairs closer
// than T_LO_R0^2 r0^2 (far inside the repulsive wall) are evaluated with pow(), as nm/cut does.

#include "atom.h"
#include "error.h"
#include "force.h"
#include "memory.h"
#include "neigh_list.h"
#include "pair.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

using namespace LAMMPS_NS;

extern "C" {
typedef void *(lammpsplugin_factory1)(void *);
typedef void *(lammpsplugin_factory2)(void *, int, char **);
typedef struct {    // layout of LAMMPS's src/lammpsplugin.h (not shipped in the wheel)
  const char *version;
  const char *style;
  const char *name;
  const char *info;
  const char *author;
  union {
    lammpsplugin_factory1 *v1;
    lammpsplugin_factory2 *v2;
  } creator;
  void *handle;
} lammpsplugin_t;
typedef void (*lammpsplugin_regfunc)(lammpsplugin_t *, void *);
}

namespace {

constexpr int DEG = 6;              // polynomial degree per interval
constexpr int STRIDE = DEG + 2;     // DEG+1 coefficients, then the interval's centre
constexpr int B_MIN = 4, B_MAX = 16;
constexpr double REL_TRUNC = 2e-17;
constexpr double T_LO_R0 = 0.6;     // polynomial from 0.6 r0 outwards; pow() closer

constexpr int CACHE_LINE = 8;      // doubles
inline double *aligned(std::vector<double> &v)
{
  const auto a = reinterpret_cast<std::uintptr_t>(v.data());
  return v.data() + ((CACHE_LINE - (a / sizeof(double)) % CACHE_LINE) % CACHE_LINE);
}

inline int64_t tkey(double t, int shift)
{
  uint64_t bits;
  std::memcpy(&bits, &t, sizeof bits);
  return (int64_t) (bits >> shift);
}

inline double tval(int64_t key, int shift)
{
  const uint64_t bits = ((uint64_t) key) << shift;
  double t;
  std::memcpy(&t, &bits, sizeof t);
  return t;
}

// Taylor coefficients of a t^p about tc, added into c[0..DEG]
void add_power(double *c, double a, double p, double tc)
{
  double term = a * std::pow(tc, p);
  for (int k = 0; k <= DEG; k++) {
    c[k] += term;
    term *= (p - k) / ((k + 1) * tc);
  }
}

// Estrin's scheme: the pairs of coefficients are independent, a dependency chain of
// ~log2(DEG) multiply-adds instead of DEG (the out-of-order window then holds more pairs)
inline double poly(const double *c, double t)
{
  const double u = t - c[DEG + 1];
  const double u2 = u * u;
  double s = (DEG % 2 == 0) ? c[DEG] : c[DEG - 1] + c[DEG] * u;
  for (int k = (DEG % 2 == 0) ? DEG - 2 : DEG - 3; k >= 0; k -= 2) s = (c[k] + c[k + 1] * u) + u2 * s;
  return s;
}

// FMA where the CPU has it, chosen when the library loads (the file is copied to run
// directories that may run on other machines, so no -march=native)
#if defined(__x86_64__) && defined(__has_attribute)
#if __has_attribute(target_clones)
#define LJW_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#endif
#endif
#ifndef LJW_CLONES
#define LJW_CLONES
#endif

}    // namespace

namespace LAMMPS_NS {

class PairNMLjw : public Pair {
 public:
  PairNMLjw(LAMMPS *lmp) : Pair(lmp)
  {
    restartinfo = 0;    // decks re-issue plugin load and the pair lines
    single_enable = 1;
  }

  ~PairNMLjw() override
  {
    if (!allocated) return;
    memory->destroy(setflag);
    memory->destroy(cutsq);
    memory->destroy(cut);
    memory->destroy(e0);
    memory->destroy(r0);
    memory->destroy(nn);
    memory->destroy(mm);
    memory->destroy(offset);
    memory->destroy(shift);
    memory->destroy(kmin);
    memory->destroy(slot);
  }

  void compute(int eflag, int vflag) override
  {
    ev_init(eflag, vflag);
    pairs(eflag);
    if (vflag_fdotr) virial_fdotr_compute();
  }

  LJW_CLONES void pairs(int eflag)
  {
    double **x = atom->x;
    double **f = atom->f;
    const int *type = atom->type;
    const int nlocal = atom->nlocal;
    const int ntp = atom->ntypes + 1;
    const double *special_lj = force->special_lj;
    const int newton_pair = force->newton_pair;
    const int inum = list->inum;
    const int *ilist = list->ilist;
    const int *numneigh = list->numneigh;
    int **firstneigh = list->firstneigh;
    double evdwl = 0.0;

    for (int ii = 0; ii < inum; ii++) {
      const int i = ilist[ii];
      const double xtmp = x[i][0], ytmp = x[i][1], ztmp = x[i][2];
      const int itype = type[i];
      const int *jlist = firstneigh[i];
      const int jnum = numneigh[i];
      const double *cutsqi = cutsq[itype];
      double fxi = 0.0, fyi = 0.0, fzi = 0.0;

      for (int jj = 0; jj < jnum; jj++) {
        int j = jlist[jj];
        const double factor_lj = special_lj[sbmask(j)];
        j &= NEIGHMASK;
        const double delx = xtmp - x[j][0];
        const double dely = ytmp - x[j][1];
        const double delz = ztmp - x[j][2];
        const double rsq = delx * delx + dely * dely + delz * delz;
        const int jtype = type[j];
        if (rsq >= cutsqi[jtype]) continue;

        const int ij = itype * ntp + jtype;
        const int64_t k = tkey(rsq, shift[itype][jtype]) - kmin[itype][jtype];
        double fpair;
        if (k >= 0) {
          fpair = poly(fptr[ij] + STRIDE * k, rsq);
          if (eflag) evdwl = poly(eptr[ij] + STRIDE * k, rsq);
        } else {
          fpair = exact(itype, jtype, rsq, evdwl);
        }
        fpair *= factor_lj;
        fxi += delx * fpair;
        fyi += dely * fpair;
        fzi += delz * fpair;
        if (newton_pair || j < nlocal) {
          f[j][0] -= delx * fpair;
          f[j][1] -= dely * fpair;
          f[j][2] -= delz * fpair;
        }
        if (evflag) ev_tally(i, j, nlocal, newton_pair, factor_lj * evdwl, 0.0, fpair, delx, dely, delz);
      }
      f[i][0] += fxi;
      f[i][1] += fyi;
      f[i][2] += fzi;
    }
  }

  void settings(int narg, char **arg) override
  {
    if (narg != 1) error->all(FLERR, "pair_style nm/ljw takes one argument: the global cutoff");
    cut_global = utils::numeric(FLERR, arg[0], false, lmp);
    if (allocated)
      for (int i = 1; i <= atom->ntypes; i++)
        for (int j = i; j <= atom->ntypes; j++)
          if (setflag[i][j]) cut[i][j] = cut_global;
  }

  void coeff(int narg, char **arg) override
  {
    if (narg < 6 || narg > 7)
      error->all(FLERR, "pair_coeff for nm/ljw: i j e0 r0 n m [cutoff], as for nm/cut");
    if (!allocated) allocate();
    int ilo, ihi, jlo, jhi;
    utils::bounds(FLERR, arg[0], 1, atom->ntypes, ilo, ihi, error);
    utils::bounds(FLERR, arg[1], 1, atom->ntypes, jlo, jhi, error);
    const double e0_one = utils::numeric(FLERR, arg[2], false, lmp);
    const double r0_one = utils::numeric(FLERR, arg[3], false, lmp);
    const double nn_one = utils::numeric(FLERR, arg[4], false, lmp);
    const double mm_one = utils::numeric(FLERR, arg[5], false, lmp);
    const double cut_one = narg == 7 ? utils::numeric(FLERR, arg[6], false, lmp) : cut_global;
    if (!(nn_one > mm_one) || !(mm_one > 0.0) || !(r0_one > 0.0))
      error->all(FLERR, "pair_coeff for nm/ljw: need n > m > 0 and r0 > 0");
    int count = 0;
    for (int i = ilo; i <= ihi; i++)
      for (int j = (jlo > i ? jlo : i); j <= jhi; j++) {
        e0[i][j] = e0_one;
        r0[i][j] = r0_one;
        nn[i][j] = nn_one;
        mm[i][j] = mm_one;
        cut[i][j] = cut_one;
        setflag[i][j] = 1;
        count++;
      }
    if (count == 0) error->all(FLERR, "pair_coeff for nm/ljw: no type pair in the given ranges");
  }

  double init_one(int i, int j) override
  {
    if (setflag[i][j] == 0)
      error->all(FLERR, "pair nm/ljw: coefficients of types {} {} not set (no mixing)", i, j);
    const double e0nm = e0[i][j] / (nn[i][j] - mm[i][j]);
    const double r0n = std::pow(r0[i][j], nn[i][j]), r0m = std::pow(r0[i][j], mm[i][j]);
    offset[i][j] = (offset_flag && cut[i][j] > 0.0)
        ? e0nm * (mm[i][j] * r0n / std::pow(cut[i][j], nn[i][j]) - nn[i][j] * r0m / std::pow(cut[i][j], mm[i][j]))
        : 0.0;

    // interval width 2^-B of t: smallest B whose Taylor remainder is below REL_TRUNC
    const double p = nn[i][j] / 2.0 + 1.0;    // steepest power of F/r: t^-p
    double binom = 1.0;
    for (int k = 0; k <= DEG; k++) binom *= (p + k) / (k + 1);
    int b = B_MIN;
    while (b < B_MAX && binom * std::pow(std::ldexp(1.0, -(b + 1)), DEG + 1) > REL_TRUNC) b++;
    const int sh = 52 - b;

    const double tlo = T_LO_R0 * T_LO_R0 * r0[i][j] * r0[i][j];
    const double thi = cut[i][j] * cut[i][j];
    const int64_t k0 = tkey(tlo, sh), k1 = tkey(thi, sh);
    const int64_t nint = k1 - k0 + 1;
    // CACHE_LINE spare doubles: each table starts on a cache line, so does every interval
    std::vector<double> ft(STRIDE * nint + CACHE_LINE, 0.0), et(STRIDE * nint + CACHE_LINE, 0.0);
    double *fa = aligned(ft), *ea = aligned(et);
    const double af = e0nm * nn[i][j] * mm[i][j];
    for (int64_t k = 0; k < nint; k++) {
      const double tc = 0.5 * (tval(k0 + k, sh) + tval(k0 + k + 1, sh));
      double *cf = fa + STRIDE * k, *ce = ea + STRIDE * k;
      add_power(cf, af * r0n, -nn[i][j] / 2.0 - 1.0, tc);
      add_power(cf, -af * r0m, -mm[i][j] / 2.0 - 1.0, tc);
      add_power(ce, e0nm * mm[i][j] * r0n, -nn[i][j] / 2.0, tc);
      add_power(ce, -e0nm * nn[i][j] * r0m, -mm[i][j] / 2.0, tc);
      ce[0] -= offset[i][j];
      cf[DEG + 1] = ce[DEG + 1] = tc;
    }
    // tables are rebuilt at every init (run, pair_write): keep one slot per type pair
    const int s = slot[i][j] >= 0 ? slot[i][j] : (int) ftab.size();
    if (s == (int) ftab.size()) {
      ftab.emplace_back();
      etab.emplace_back();
    }
    ftab[s] = std::move(ft);
    etab[s] = std::move(et);

    slot[i][j] = slot[j][i] = s;
    const int n1 = atom->ntypes + 1;
    fptr.resize(n1 * n1, nullptr);
    eptr.resize(n1 * n1, nullptr);
    fptr[i * n1 + j] = fptr[j * n1 + i] = aligned(ftab[s]);
    eptr[i * n1 + j] = eptr[j * n1 + i] = aligned(etab[s]);
    shift[i][j] = shift[j][i] = sh;
    kmin[i][j] = kmin[j][i] = k0;
    e0[j][i] = e0[i][j];
    r0[j][i] = r0[i][j];
    nn[j][i] = nn[i][j];
    mm[j][i] = mm[i][j];
    offset[j][i] = offset[i][j];
    return cut[i][j];
  }

  double single(int, int, int itype, int jtype, double rsq, double, double factor_lj, double &fforce) override
  {
    const int64_t k = tkey(rsq, shift[itype][jtype]) - kmin[itype][jtype];
    double e, fr;
    if (k >= 0) {
      const int ij = itype * (atom->ntypes + 1) + jtype;
      fr = poly(fptr[ij] + STRIDE * k, rsq);
      e = poly(eptr[ij] + STRIDE * k, rsq);
    } else {
      fr = exact(itype, jtype, rsq, e);
    }
    fforce = factor_lj * fr;
    return factor_lj * e;
  }

  void *extract(const char *str, int &dim) override
  {
    dim = 2;
    if (strcmp(str, "e0") == 0) return (void *) e0;
    if (strcmp(str, "r0") == 0) return (void *) r0;
    if (strcmp(str, "nn") == 0) return (void *) nn;
    if (strcmp(str, "mm") == 0) return (void *) mm;
    return nullptr;
  }

 private:
  double cut_global = 0.0;
  double **cut = nullptr, **e0 = nullptr, **r0 = nullptr, **nn = nullptr, **mm = nullptr, **offset = nullptr;
  int **shift = nullptr, **slot = nullptr;
  int64_t **kmin = nullptr;
  std::vector<std::vector<double>> ftab, etab;    // one per type pair: STRIDE doubles per interval
  std::vector<const double *> fptr, eptr;           // [itype * (ntypes + 1) + jtype] -> its table

  // nm/cut's own expressions (pairs inside T_LO_R0 r0)
  double exact(int it, int jt, double rsq, double &e) const
  {
    const double r = std::sqrt(rsq);
    const double e0nm = e0[it][jt] / (nn[it][jt] - mm[it][jt]);
    const double rn = std::pow(r0[it][jt] / r, nn[it][jt]), rm = std::pow(r0[it][jt] / r, mm[it][jt]);
    e = e0nm * (mm[it][jt] * rn - nn[it][jt] * rm) - offset[it][jt];
    return e0nm * nn[it][jt] * mm[it][jt] * (rn - rm) / rsq;
  }

  void allocate()
  {
    allocated = 1;
    const int n = atom->ntypes + 1;
    memory->create(setflag, n, n, "pair:setflag");
    memory->create(cutsq, n, n, "pair:cutsq");
    memory->create(cut, n, n, "pair:cut");
    memory->create(e0, n, n, "pair:e0");
    memory->create(r0, n, n, "pair:r0");
    memory->create(nn, n, n, "pair:nn");
    memory->create(mm, n, n, "pair:mm");
    memory->create(offset, n, n, "pair:offset");
    memory->create(shift, n, n, "pair:shift");
    memory->create(kmin, n, n, "pair:kmin");
    memory->create(slot, n, n, "pair:slot");
    for (int i = 0; i < n; i++)
      for (int j = 0; j < n; j++) {
        setflag[i][j] = 0;
        slot[i][j] = -1;
      }
  }
};

}    // namespace LAMMPS_NS

static Pair *nm_ljw_creator(LAMMPS *lmp)
{
  return new PairNMLjw(lmp);
}

extern "C" void lammpsplugin_init(void *lmp, void *handle, void *regfunc)
{
  lammpsplugin_t plugin;
  auto register_plugin = (lammpsplugin_regfunc) regfunc;
  plugin.version = ((LAMMPS *) lmp)->version;    // built against this very LAMMPS (cache key)
  plugin.style = "pair";
  plugin.name = "nm/ljw";
  plugin.info = "n-m pair style, nm/cut's function without pow() (ljworkflow)";
  plugin.author = "ljworkflow";
  plugin.creator.v1 = (lammpsplugin_factory1 *) &nm_ljw_creator;
  plugin.handle = handle;
  (*register_plugin)(&plugin, lmp);
}
