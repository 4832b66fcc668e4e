"""Numba source of a :class:`~mechatron.modeling.LagrangianModel`'s closed-loop parts, cached on disk.

The generated module (readable Python, one per model and gain count, named by a hash of the
model's expressions) holds

- ``prepare(theta, work)``: ``work = [theta (n_theta), constants (n_k), sin/cos scratch]``; the
  constants are the parameter-only coefficients of the equations, computed once per design;
- ``output(work, q, dq, y, dy, Jy)``: the sine and cosine of each coordinate once (left in the
  scratch for ``dynamics``), then y, Jy and ``dy = Jy dq``;
- ``dynamics(work, q, dq, u, ddq)``: M and ``B u - C dq - G - b dq`` at this state and an
  unrolled LDL^T solve; returns False (a failed evaluation) where M is not positive definite in
  floating point (a pivot ``<= 0``, NaN or inf);
- ``output_lanes(S, at, l)``, ``dynamics_lanes(S, at, l)``: the same arithmetic, in the same
  order, on lane ``l`` of the lane kernel's buffer (:class:`mechatron.simulation.LaneParts`), so
  that the two kernels agree bit for bit.

How the expressions are prepared: each is trig-expanded, ``sin q_i``, ``cos q_i`` become
symbols, it is written as a polynomial in them and in ``q, dq, u`` whose coefficients are
parameter-only (hoisted into ``prepare``), ``sin^2 = 1 - cos^2`` is applied, and the
expressions of a part share common subexpressions (``sympy.cse``). An expression that is not
such a polynomial (``sin(q1 / 2)``, say) is kept as it is. Only arithmetic, ``sincos`` (real:
fdlibm-style; complex: numpy) and numpy functions appear, with comparisons on real parts, so
the one-design parts accept complex ``theta`` (complex-step derivatives).
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
import tempfile
from pathlib import Path

import numba
import sympy as sp
from sympy.printing.numpy import NumPyPrinter

_HERE = Path(__file__).resolve().parent
_SOURCES = ("codegen.py", "lagrangian.py", "runtime.py")
_TEMP_DIR: list = []


class _Printer(NumPyPrinter):
    """numpy-style printing with our local names, ``x*x`` for small powers, floats for rationals."""

    def __init__(self, names: dict):
        super().__init__({"fully_qualified_modules": True})
        self.names = names

    def _print_Symbol(self, expr):
        return self.names.get(expr, expr.name)

    _print_Dummy = _print_Symbol

    def _print_Rational(self, expr):
        return repr(float(expr.p) / float(expr.q))

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.base, expr.exp
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, 100)
            return "(" + "*".join([b] * int(exp)) + ")"
        if exp.is_Integer and int(exp) == -1:
            return f"(1.0/{self.parenthesize(base, 100)})"
        if exp.is_Integer and -4 <= int(exp) <= -2:
            b = self.parenthesize(base, 100)
            return "(1.0/(" + "*".join([b] * -int(exp)) + "))"
        return super()._print_Pow(expr, rational=rational)

    def doprint(self, expr, assign_to=None):
        return super().doprint(expr, assign_to).replace("numpy.", "np.")


def model_key(model, n_gains: int) -> str:
    """Hash of the model's expressions, symbols and gain count, of this package's source and of
    numba's version (20 hex digits): the generated module's name."""
    digest = hashlib.sha256()
    for part in (model.coordinates, model.velocities, model.parameters):
        digest.update(repr([(s.name, sorted(s.assumptions0.items())) for s in part]).encode() + b"\0")
    for expr in (model.kinetic_energy, model.potential_energy, model.outputs_expr, model.input_matrix_expr,
                 sp.Matrix(model.friction_expr)):
        digest.update(sp.srepr(expr).encode() + b"\0")
    digest.update(f"{n_gains}\0{numba.__version__}\0".encode())
    for name in _SOURCES:
        digest.update((_HERE / name).read_bytes() + b"\0")
    return digest.hexdigest()[:20]


# -- expression preparation ---------------------------------------------------------------
class _Prepared:
    """The model's expressions rewritten for code generation (see the module docstring)."""

    def __init__(self, model):
        n, m = model.n_coordinates, model.n_inputs
        self.q, self.dq = model.coordinates, model.velocities
        self.params = model.parameters
        self.u = [sp.Dummy(f"u{j}") for j in range(m)]
        self.sin = [sp.Dummy(f"sin_{s.name}") for s in self.q]
        self.cos = [sp.Dummy(f"cos_{s.name}") for s in self.q]
        trig = {}
        for i, s in enumerate(self.q):
            trig[sp.sin(s)], trig[sp.cos(s)] = self.sin[i], self.cos[i]
        self._trig = trig
        self._gens = self.sin + self.cos + list(self.q) + list(self.dq) + self.u
        self.constants: list[tuple[sp.Symbol, sp.Expr]] = []  # (k_j, parameter-only expression)
        self._constant_of: dict = {}
        u = sp.Matrix(self.u)
        rhs = model.input_matrix_expr * u - model.coriolis_expr - model.gravity_expr - sp.Matrix(
            [b * v for b, v in zip(model.friction_expr, self.dq)])
        M = model.mass_matrix_expr
        self.mass = {(i, j): self._rewrite(M[i, j]) for i in range(n) for j in range(i, n)}
        self.rhs = [self._rewrite(rhs[i]) for i in range(n)]
        self.y = [self._rewrite(e) for e in model.outputs_expr]
        Jy = model.output_jacobian_expr
        self.Jy = {(i, j): self._rewrite(Jy[i, j]) for i in range(model.n_outputs) for j in range(n)}
        used = set()
        for e in [*self.mass.values(), *self.rhs, *self.y, *self.Jy.values()]:
            used |= e.free_symbols
        self.trig_coordinates = [i for i in range(n) if self.sin[i] in used or self.cos[i] in used]

    def _constant(self, coeff: sp.Expr) -> sp.Expr:
        """A parameter-only coefficient as a number, a parameter, or +-k_j (hoisted, deduplicated)."""
        if not coeff.free_symbols or coeff in self.params or -coeff in self.params:
            return coeff  # a number (pi too) or a parameter: inline
        if coeff in self._constant_of:
            return self._constant_of[coeff]
        if -coeff in self._constant_of:
            return -self._constant_of[-coeff]
        k = sp.Dummy(f"k{len(self.constants)}")
        self.constants.append((k, coeff))
        self._constant_of[coeff] = k
        return k

    def _rewrite(self, expr: sp.Expr) -> sp.Expr:
        expr = sp.expand_trig(expr).xreplace(self._trig)
        try:
            poly = sp.Poly(sp.expand(expr), *self._gens)
        except (sp.PolynomialError, sp.GeneratorsNeeded):
            return expr
        terms = {}
        for monom, coeff in poly.terms():
            if not coeff.free_symbols <= set(self.params):
                return expr  # not a polynomial with parameter-only coefficients: keep as it is
            terms[monom] = terms.get(monom, 0) + coeff
        n = len(self.q)
        changed = True
        while changed:  # sin^2 q_i = 1 - cos^2 q_i, until every sine has degree <= 1
            changed = False
            for monom in list(terms):
                for i in range(n):
                    if monom[i] >= 2:
                        coeff = terms.pop(monom)
                        lower = list(monom)
                        lower[i] -= 2
                        shifted = list(lower)
                        shifted[n + i] += 2
                        for key, sign in ((tuple(lower), 1), (tuple(shifted), -1)):
                            terms[key] = terms.get(key, 0) + sign * coeff
                        changed = True
                        break
        out = sp.Integer(0)
        for monom in sorted(terms, reverse=True):
            coeff = sp.expand(terms[monom])
            if coeff == 0:
                continue
            factor = sp.Mul(*[g ** e for g, e in zip(self._gens, monom) if e])
            out += self._constant(coeff) * factor
        return out


# -- source emission ----------------------------------------------------------------------
_DECORATOR = '@numba.njit(cache=True, error_model="numpy", inline="always")'


def _block(prepared_exprs: list, names: dict, printer: _Printer, tag: str) -> tuple[list[str], list[str]]:
    """CSE over ``prepared_exprs``; returns (assignment lines, printed reduced expressions)."""
    symbols = sp.numbered_symbols(f"t{tag}_", cls=sp.Dummy)
    replacements, reduced = sp.cse(prepared_exprs, symbols=symbols)
    lines = []
    for sym, value in replacements:
        names[sym] = sym.name
        lines.append(f"{sym.name} = {printer.doprint(value)}")
    return lines, [printer.doprint(e) for e in reduced]


def _ldl_lines(n: int, zero: set) -> list[str]:
    """Unrolled LDL^T solve of ``M a = r`` (locals M_i_j for i <= j, r_i) into a_i, with ``ok``;
    terms with a structurally zero factor (names in ``zero``) are left out."""
    lines, zero = [], set(zero)

    def total(first: str, terms: list[tuple[str, str]]) -> str:
        kept = [f"{a} * {b}" for a, b in terms if a not in zero and b not in zero]
        if first in zero:
            return " - ".join(["0.0"] + kept) if kept else "0.0"
        return " - ".join([first] + kept)

    lines.append("ok = True")
    for j in range(n):
        d = total(f"M_{j}_{j}", [(f"L_{j}_{k}", f"E_{j}_{k}") for k in range(j)])
        lines.append(f"D_{j} = {d}")
        lines.append(f"ok = ok & (D_{j}.real > 0.0) & (abs(D_{j}.real) < np.inf) & (abs(D_{j}.imag) < np.inf)")
        lines.append(f"inv_{j} = 1.0 / D_{j}")
        for i in range(j + 1, n):
            value = total(f"M_{j}_{i}", [(f"L_{i}_{k}", f"E_{j}_{k}") for k in range(j)])
            if value == "0.0":
                zero |= {f"E_{i}_{j}", f"L_{i}_{j}"}
                continue
            lines.append(f"E_{i}_{j} = {value}")
            lines.append(f"L_{i}_{j} = E_{i}_{j} * inv_{j}")
    for i in range(n):
        value = total(f"r_{i}", [(f"L_{i}_{k}", f"z_{k}") for k in range(i)])
        if value == "0.0":
            zero.add(f"z_{i}")
            lines.append(f"z_{i} = 0.0")
        else:
            lines.append(f"z_{i} = {value}")
    for i in reversed(range(n)):
        first = f"z_{i} * inv_{i}"
        kept = [f"L_{k}_{i} * a_{k}" for k in range(i + 1, n) if f"L_{k}_{i}" not in zero]
        lines.append(f"a_{i} = " + " - ".join([first] + kept))
    return lines


def _source(model, prepared: _Prepared, n_gains: int, key: str) -> str:
    n, ny, m = model.n_coordinates, model.n_outputs, model.n_inputs
    n_theta = model.n_plant_parameters + n_gains
    n_k = len(prepared.constants)
    trig_at = n_theta + n_k
    trig_slot = {i: trig_at + 2 * r for r, i in enumerate(prepared.trig_coordinates)}
    n_work = max(1, trig_at + 2 * len(prepared.trig_coordinates))
    ids = model._identifiers
    names = {}
    for k, s in enumerate(prepared.params):
        names[s] = f"p_{ids[s]}"
    for i, s in enumerate(prepared.q):
        names[s] = f"q_{ids[s]}"
        names[prepared.sin[i]] = f"sin_{ids[s]}"
        names[prepared.cos[i]] = f"cos_{ids[s]}"
    for i, s in enumerate(prepared.dq):
        names[s] = f"v_{ids[s]}"
    for j, s in enumerate(prepared.u):
        names[s] = f"u{j}"
    for j, (k, _) in enumerate(prepared.constants):
        names[k] = f"k{j}"
    printer = _Printer(names)

    def reads(exprs, one: bool, with_trig: bool) -> list[str]:
        """Local reads of the parameters, constants, coordinates, rates, inputs the expressions use."""
        used = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
        out = []
        for k, s in enumerate(prepared.params):
            if s in used:
                out.append(f"{names[s]} = " + (f"work[{k}]" if one else f"S[w + {k} * L]"))
        for j, (k, _) in enumerate(prepared.constants):
            if k in used:
                out.append(f"k{j} = " + (f"work[{n_theta + j}]" if one else f"S[w + {n_theta + j} * L]"))
        for i, s in enumerate(prepared.q):
            if s in used:
                out.append(f"{names[s]} = " + (f"q[{i}]" if one else f"S[q + {i} * L]"))
        for i, s in enumerate(prepared.dq):
            if s in used:
                out.append(f"{names[s]} = " + (f"dq[{i}]" if one else f"S[dq + {i} * L]"))
        for j, s in enumerate(prepared.u):
            if s in used:
                out.append(f"u{j} = " + (f"u[{j}]" if one else f"S[u + {j} * L]"))
        if with_trig:
            for i in prepared.trig_coordinates:
                sn, cn = names[prepared.sin[i]], names[prepared.cos[i]]
                slot = trig_slot[i]
                out.append(f"{sn} = " + (f"work[{slot}]" if one else f"S[w + {slot} * L]"))
                out.append(f"{cn} = " + (f"work[{slot + 1}]" if one else f"S[w + {slot + 1} * L]"))
        return out

    # output: y, Jy (CSE together), dy = Jy dq
    out_exprs = prepared.y + [prepared.Jy[i, j] for i in range(ny) for j in range(n)]
    out_lines, out_printed = _block(out_exprs, names, printer, "y")
    out_values = [f"y_{i} = {out_printed[i]}" for i in range(ny)]
    jy_zero = set()
    for i in range(ny):
        for j in range(n):
            text = out_printed[ny + i * n + j]
            out_values.append(f"J_{i}_{j} = {text}")
            if prepared.Jy[i, j] == 0:
                jy_zero.add((i, j))
    for i in range(ny):
        terms = [f"J_{i}_{j} * {names[prepared.dq[j]]}" for j in range(n) if (i, j) not in jy_zero]
        out_values.append(f"dy_{i} = " + (" + ".join(terms) if terms else "0.0"))
    dq_reads = {j: f"{names[prepared.dq[j]]}" for j in range(n)}

    def output_part(one: bool) -> list[str]:
        body = []
        if not one:
            body += ["L = at.lanes", "w, q, dq = at.work * L + l, at.q * L + l, at.dq * L + l",
                     "y, dy, jy = at.y * L + l, at.dy * L + l, at.Jy * L + l"]
        symbols_used = out_exprs + [prepared.q[i] for i in prepared.trig_coordinates]
        body += reads(symbols_used, one, with_trig=False)
        body += [f"{dq_reads[j]} = " + (f"dq[{j}]" if one else f"S[dq + {j} * L]") for j in range(n)
                 if prepared.dq[j] not in set().union(*(e.free_symbols for e in out_exprs))]
        for i in prepared.trig_coordinates:
            sn, cn, qn = names[prepared.sin[i]], names[prepared.cos[i]], names[prepared.q[i]]
            body.append(f"{sn}, {cn} = " + ("sincos" if one else "sincos_lane") + f"({qn})")
            slot = trig_slot[i]
            if one:
                body.append(f"work[{slot}], work[{slot + 1}] = {sn}, {cn}")
            else:
                body.append(f"S[w + {slot} * L], S[w + {slot + 1} * L] = {sn}, {cn}")
        body += out_lines + out_values
        for i in range(ny):
            body.append((f"y[{i}]" if one else f"S[y + {i} * L]") + f" = y_{i}")
            body.append((f"dy[{i}]" if one else f"S[dy + {i} * L]") + f" = dy_{i}")
            for j in range(n):
                body.append((f"Jy[{i}, {j}]" if one else f"S[jy + {i * n + j} * L]") + f" = J_{i}_{j}")
        return body + ["return True"]

    # dynamics: M (upper triangle) and the right-hand side (CSE together), LDL^T
    keys = sorted(prepared.mass)
    dyn_exprs = [prepared.mass[key] for key in keys] + prepared.rhs
    dyn_lines, dyn_printed = _block(dyn_exprs, names, printer, "d")
    zero = {f"M_{i}_{j}" for (i, j) in keys if prepared.mass[i, j] == 0}
    zero |= {f"r_{i}" for i in range(n) if prepared.rhs[i] == 0}
    dyn_values = [f"M_{i}_{j} = {dyn_printed[k]}" for k, (i, j) in enumerate(keys) if f"M_{i}_{j}" not in zero]
    dyn_values += [f"r_{i} = {dyn_printed[len(keys) + i]}" for i in range(n) if f"r_{i}" not in zero]
    solve = _ldl_lines(n, zero)

    def dynamics_part(one: bool) -> list[str]:
        body = []
        if not one:
            body += ["L = at.lanes", "w, q, dq = at.work * L + l, at.q * L + l, at.dq * L + l",
                     "u, ddq = at.u * L + l, at.ddq * L + l"]
        body += reads(dyn_exprs, one, with_trig=True)
        body += dyn_lines + dyn_values + solve
        body += [(f"ddq[{i}]" if one else f"S[ddq + {i} * L]") + f" = a_{i}" for i in range(n)]
        return body + ["return ok"]

    # prepare: theta, then the constants
    k_lines, k_printed = _block([c for _, c in prepared.constants], names, printer, "k")
    used = set().union(*(c.free_symbols for _, c in prepared.constants)) if prepared.constants else set()
    prep = [f"for i in range({n_theta}):", "    work[i] = theta[i]"]
    prep += [f"{names[s]} = theta[{k}]" for k, s in enumerate(prepared.params) if s in used]
    prep += k_lines + [f"work[{n_theta + j}] = {text}" for j, text in enumerate(k_printed)]

    def function(signature: str, doc: str, body: list[str]) -> list[str]:
        return [_DECORATOR, f"def {signature}:", f'    """{doc}"""'] + ["    " + line for line in body] + ["", ""]

    q_names = ", ".join(s.name for s in model.coordinates)
    header = [
        f'"""Generated by mechatron.modeling from a LagrangianModel (coordinates {q_names}); do not edit.',
        "",
        f"theta = [{', '.join(model.parameter_names)}] + {n_gains} gains; work = [theta ({n_theta}), "
        f"constants k0.. ({n_k}), sin, cos of {', '.join(model.coordinates[i].name for i in prepared.trig_coordinates) or 'none'}]."
        '"""', "",
        "import numba", "import numpy as np", "",
        "from mechatron.modeling.runtime import LANE_LIMIT, sincos, sincos_lane", "",
        f'MODEL_KEY = "{key}"',
        f"N_THETA, N_CONSTANTS, N_WORK = {n_theta}, {n_k}, {n_work}",
        f"N_JOINTS, N_OUTPUTS, N_INPUTS = {n}, {ny}, {m}", "", "",
    ]
    constants_doc = "; ".join(f"k{j} = {sp.sstr(c)}" for j, (_, c) in enumerate(prepared.constants))
    body = header
    body += function("prepare(theta, work)", f"work = [theta, constants]: {constants_doc or 'none'}.", prep)
    body += function("output(work, q, dq, y, dy, Jy)",
                     "Outputs y (n_y,), their rates dy and Jacobian Jy (n_y, n); the sines and cosines of the "
                     "coordinates into work.", output_part(True))
    body += function("dynamics(work, q, dq, u, ddq)",
                     "ddq (n,) from M ddq = B u - C dq - G - b dq (after output at this state); False where M "
                     "is not positive definite.", dynamics_part(True))
    body += function("output_lanes(S, at, l)", "output on lane l of the lane buffer S (same arithmetic).",
                     output_part(False))
    body += function("dynamics_lanes(S, at, l)", "dynamics on lane l of the lane buffer S (same arithmetic).",
                     dynamics_part(False))
    return "\n".join(body).rstrip() + "\n"


# -- the module on disk ------------------------------------------------------------------------
def _directory() -> Path:
    from mechatron.simulation import kernel_cache_dir

    directory = kernel_cache_dir()
    if directory is None:  # no disk cache: a temporary directory for this process
        if not _TEMP_DIR:
            _TEMP_DIR.append(Path(tempfile.mkdtemp(prefix="mechatron-models-")))
        return _TEMP_DIR[0]
    return directory / "models"


def _seal(source: str) -> str:
    return source + f"# sha256 {hashlib.sha256(source.encode()).hexdigest()}\n"


def _sealed(text: str) -> bool:
    body, _, last = text.rstrip("\n").rpartition("\n")
    return last == f"# sha256 {hashlib.sha256((body + chr(10)).encode()).hexdigest()}"


def generate(model, n_gains: int):
    """The imported generated module of ``model`` with ``n_gains`` gains: loaded from the cache
    directory where a sealed file of that key is there, else generated and written."""
    from mechatron.atomic import write_bytes_atomic

    key = model_key(model, n_gains)
    name = f"mechatron_model_{key}"
    if name in sys.modules:
        return sys.modules[name]
    path = _directory() / f"{name}.py"
    try:
        text = path.read_text() if path.exists() else None
    except (OSError, UnicodeDecodeError):
        text = None
    if text is None or not _sealed(text):
        text = _seal(_source(model, _Prepared(model), n_gains, key))
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, text.encode())
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # numba's cache and the kernel's own module import it by this name
    spec.loader.exec_module(module)
    return module


def source_of(model, n_gains: int) -> str:
    """The generated source of ``model`` (without reading or writing the cache)."""
    return _source(model, _Prepared(model), n_gains, model_key(model, n_gains))
