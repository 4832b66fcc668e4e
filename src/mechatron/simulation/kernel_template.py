"""The template of a closed loop's compiled kernels: the one-design kernel (``kernel``), the lane
kernel (``lane_kernel``) and their helpers, as module-level numba functions of the loop's parts and
dimensions.

Not a module to import: it reads names it does not define, which :mod:`mechatron.simulation.cache`
provides. :func:`~mechatron.simulation.cache.render_kernel_module` writes it out after a header that
imports the loop's parts by name and sets its constants (``cache = True``: numba caches the module
on disk); :func:`~mechatron.simulation.cache.exec_kernel_template` runs it in a namespace holding
the parts themselves (``cache = False``), for loops whose parts cannot be imported by name. Both
give the same code, hence the same results bit for bit.

The names it reads: the parts ``reference, output, control, dynamics, running_cost, prepare,
lane_output, lane_control, lane_dynamics, lane_cost, lane_reference``; the dimensions ``nq, ny,
nu, nc, nx, nw, n_lanes, n_theta``; the flags ``time_only, lane_ref, final_cost, fastmath,
cache`` and ``lane_rk4`` (the lane kernel's integrator: a module per integrator, so that the first
call compiles only the stages it runs); the lane layout ``at`` and ``L_*`` rows (:func:`~mechatron.simulation.loop.lane_layout`);
and ``numba``, ``np``, the status codes, ``relative_excess``.
"""
# ruff: noqa: F821 (the names above come from the header or the namespace)

if __name__ == "mechatron.simulation.kernel_template":
    raise ImportError("mechatron.simulation.kernel_template is a template, rendered by mechatron.simulation.cache; "
                      "it is not imported")


@numba.njit(cache=cache, inline="always", fastmath=fastmath)
def fetch_reference(theta, t, row, r, dr, ref_t, tab_r, tab_dr, tab_ok):
    # r, dr at time t: row ``row`` of the batch's table (a time-only reference), else
    # evaluated, reusing the held value where t repeats (RK4's two mid-step stages)
    if time_only:
        if not tab_ok[row]:
            return False
        for k in range(ny):
            r[k] = tab_r[row, k]
            dr[k] = tab_dr[row, k]
        return True
    if t != ref_t[0]:
        if not reference(theta, t, r, dr):
            return False
        ref_t[0] = t
    return True

@numba.njit(cache=cache, inline="always", fastmath=fastmath)
def derivative(theta, work, x, q, dq, ie, dx, r, dr, y, dy, Jy, e, de, u, ddq):
    for i in range(nq):  # the parts get whole arrays, not views of x (no view per call)
        q[i] = x[i]
        dq[i] = x[nq + i]
    for i in range(ny):
        ie[i] = x[2 * nq + i]
    if not output(work, q, dq, y, dy, Jy):
        return OUTPUT_FAILED
    for i in range(ny):
        e[i] = r[i] - y[i]
        de[i] = dr[i] - dy[i]
    control(theta, e, de, ie, Jy, u)
    for j in range(nu):
        if not np.isfinite(u[j]):
            return DIVERGED
    if not dynamics(work, q, dq, u, ddq):
        return DYNAMICS_FAILED
    for i in range(nq):
        dx[i] = dq[i]
        dx[nq + i] = ddq[i]
    for i in range(ny):
        dx[2 * nq + i] = e[i]
    return COMPLETED

@numba.njit(cache=cache, fastmath=fastmath)
def tabulate(thetas, dt, n_steps, sub):
    # a time-only reference, tabulated once for the batch: row sub*i at t_i, sub*i + 1 at t_i + dt/2
    n_rows = sub * n_steps + 1 if time_only else 1
    tab_r = np.zeros((n_rows, ny), dtype=thetas.dtype)
    tab_dr = np.zeros((n_rows, ny), dtype=thetas.dtype)
    tab_ok = np.zeros(n_rows, dtype=np.bool_)
    if time_only and thetas.shape[0] > 0:
        r0, dr0 = np.zeros(ny, dtype=thetas.dtype), np.zeros(ny, dtype=thetas.dtype)
        for row in range(n_rows):
            t = (row // sub) * dt + (0.5 * dt if row % sub == 1 else 0.0)
            tab_ok[row] = reference(thetas[0], t, r0, dr0)
            for k in range(ny):
                tab_r[row, k] = r0[k]
                tab_dr[row, k] = dr0[k]
    return tab_r, tab_dr, tab_ok

@numba.njit(cache=cache, parallel=True, fastmath=fastmath)
def kernel(thetas, x0, dt, n_steps, use_rk4, u_max, tol, record,
           costs, status, peak, excess, samples, peak_u, rec_y, rec_r, rec_u, rec_x, start):
    # start (N,): the sample each row starts at; a row starting later than 0 resumes one the
    # lane kernel handed over, from x0[n] with its accumulators as given
    sub = 2 if use_rk4 else 1
    tab_r, tab_dr, tab_ok = tabulate(thetas, dt, n_steps, sub)
    for n in numba.prange(thetas.shape[0]):
        theta = thetas[n]
        real = theta.dtype
        x = (x0[n] if x0.shape[0] > 1 else x0[0]).copy()  # one start for all rows, or one per row
        dx = np.empty(nx, dtype=real)
        k_sum = np.empty(nx, dtype=real)
        x_stage = np.empty(nx, dtype=real)
        r, dr = np.empty(ny, dtype=real), np.empty(ny, dtype=real)
        ref_t = np.full(1, np.nan)  # time of the reference held in r, dr
        y, dy = np.empty(ny, dtype=real), np.empty(ny, dtype=real)
        Jy = np.empty((ny, nq), dtype=real)
        e, de = np.empty(ny, dtype=real), np.empty(ny, dtype=real)
        u, u_stage = np.empty(nu, dtype=real), np.empty(nu, dtype=real)
        ddq = np.empty(nq, dtype=real)
        cost = np.empty(nc, dtype=real)
        work = np.zeros(nw, dtype=real)
        q, dq, ie = np.empty(nq, dtype=real), np.empty(nq, dtype=real), np.empty(ny, dtype=real)
        first = start[n]
        if first == 0:
            for c in range(nc):
                costs[n, c] = 0.0
            for j in range(nu):
                peak[n, j] = 0.0
                peak_u[n, j] = 0.0
                excess[n, j] = 0.0
        code = COMPLETED
        for p in range(theta.size):
            if not np.isfinite(theta[p]):
                code = INVALID_DESIGN
        if code == COMPLETED:
            prepare(theta, work)  # once per design
        done = first
        i = first
        while code == COMPLETED and i <= n_steps:
            t = i * dt
            if not fetch_reference(theta, t, sub * i, r, dr, ref_t, tab_r, tab_dr, tab_ok):
                code = REFERENCE_FAILED
                break
            code = derivative(theta, work, x, q, dq, ie, dx, r, dr, y, dy, Jy, e, de, u, ddq)
            if code != COMPLETED:
                break
            for j in range(nu):
                a = abs(u[j].real)
                if a > peak[n, j]:
                    peak[n, j] = a
                    peak_u[n, j] = u[j]
                if a > u_max[j]:
                    excess[n, j] += (a - u_max[j]) / u_max[j]
            if record:
                for k in range(ny):
                    rec_y[n, i, k] = y[k]
                    rec_r[n, i, k] = r[k]
                for k in range(nu):
                    rec_u[n, i, k] = u[k]
                for k in range(nx):
                    rec_x[n, i, k] = x[k]
            done = i + 1
            if i == n_steps:
                if final_cost:  # a compile-time constant: without it the loop is the left sum's, as compiled before
                    running_cost(work, t, q, dq, e, u, cost)
                    for c in range(nc):
                        costs[n, c] += cost[c] * dt
                        if not np.isfinite(costs[n, c]):
                            code = DIVERGED
                break
            running_cost(work, t, q, dq, e, u, cost)  # q, dq still hold x (stage 1 at t_i)
            for c in range(nc):
                costs[n, c] += cost[c] * dt
                if not np.isfinite(costs[n, c]):
                    code = DIVERGED
            if code != COMPLETED:
                break
            if use_rk4:
                # classical RK4: k1 = dx (already evaluated at t_i)
                for k in range(nx):
                    k_sum[k] = dx[k]
                    x_stage[k] = x[k] + 0.5 * dt * dx[k]
                for stage in range(3):
                    # at t_i + dt/2 (twice), then at t_{i+1} = (i + 1) dt, the next sample's time (so
                    # that its first evaluation reuses it)
                    t_stage = t + 0.5 * dt if stage < 2 else (i + 1) * dt
                    row = sub * i + 1 if stage < 2 else sub * (i + 1)
                    if not fetch_reference(theta, t_stage, row, r, dr, ref_t, tab_r, tab_dr, tab_ok):
                        code = REFERENCE_FAILED
                        break
                    code = derivative(theta, work, x_stage, q, dq, ie, dx, r, dr, y, dy, Jy, e, de, u_stage, ddq)
                    if code != COMPLETED:
                        break
                    w = 2.0 if stage < 2 else 1.0
                    step_next = 0.5 * dt if stage == 0 else dt
                    for k in range(nx):
                        k_sum[k] += w * dx[k]
                        x_stage[k] = x[k] + step_next * dx[k]
                if code != COMPLETED:
                    break
                for k in range(nx):
                    x[k] += dt / 6.0 * k_sum[k]
            else:
                for k in range(nx):
                    x[k] += dt * dx[k]
            for k in range(nx):
                if not (abs(x[k].real) < tol):  # also catches NaN
                    code = DIVERGED
            i += 1
        status[n] = code
        samples[n] = done

@numba.njit(cache=cache, inline="always", fastmath=fastmath, error_model="numpy")
def lane_derivative(S, l):
    # the closed loop's derivative on lane l at its state x, into dx (no early exit, so that
    # it vectorises): the first failure's code
    for i in range(nq):
        S[(at.q + i) * n_lanes + l] = S[(at.x + i) * n_lanes + l]
        S[(at.dq + i) * n_lanes + l] = S[(at.x + nq + i) * n_lanes + l]
    for i in range(ny):
        S[(at.ie + i) * n_lanes + l] = S[(at.x + 2 * nq + i) * n_lanes + l]
    ok_out = lane_output(S, at, l)
    for i in range(ny):
        S[(at.e + i) * n_lanes + l] = S[(at.r + i) * n_lanes + l] - S[(at.y + i) * n_lanes + l]
        S[(at.de + i) * n_lanes + l] = S[(at.dr + i) * n_lanes + l] - S[(at.dy + i) * n_lanes + l]
    lane_control(S, at, l)
    finite = True
    for j in range(nu):
        finite = finite & (abs(S[(at.u + j) * n_lanes + l]) < np.inf)
    ok_dyn = lane_dynamics(S, at, l)
    for i in range(nq):
        S[(L_DX + i) * n_lanes + l] = S[(at.dq + i) * n_lanes + l]
        S[(L_DX + nq + i) * n_lanes + l] = S[(at.ddq + i) * n_lanes + l]
    for i in range(ny):
        S[(L_DX + 2 * nq + i) * n_lanes + l] = S[(at.e + i) * n_lanes + l]
    code = COMPLETED if ok_dyn else DYNAMICS_FAILED
    code = code if finite else DIVERGED
    return code if ok_out else OUTPUT_FAILED

@numba.njit(cache=cache, inline="always", fastmath=fastmath, error_model="numpy")
def lane_stage(S, l, stage, use_rk4, dt, h, weight, limit):
    # stage ``stage`` of lane l's sample (see lane_chunk); a function of its own, so that no
    # value of the loop over the lanes lives past it (the loop would not vectorise)
    if stage == 0:
        for k in range(nx):
            S[(at.x + k) * n_lanes + l] = S[(L_XX + k) * n_lanes + l]
    inside = True
    for k in range(nx):
        inside = inside & (abs(S[(at.x + k) * n_lanes + l]) < limit)
    if lane_ref and (stage == 1 or stage == 3 or not use_rk4):
        # at the one-design kernel's stage times: t_i + dt/2 (stage 2 keeps stage 1's), t_{i+1}
        # (the next sample's stage 0 keeps it; a lane's first sample has it from lane_chunk), and
        # Euler's t_i
        if stage == 1:
            t = S[(L_TIME) * n_lanes + l] + 0.5 * dt
        elif stage == 3:
            t = (S[(L_STEP) * n_lanes + l] + 1.0) * dt
        else:
            t = S[(L_TIME) * n_lanes + l]
        S[(L_REF_OK) * n_lanes + l] = 1.0 if lane_reference(S, at, t, l) else 0.0
    code = lane_derivative(S, l)
    code = code if S[(L_REF_OK) * n_lanes + l] > 0.5 else REFERENCE_FAILED
    if stage == 0:
        S[(L_FIRST_CODE) * n_lanes + l] = code
        S[(L_HANDED) * n_lanes + l] = 0.0 if inside else 1.0
        S[(L_STAGE_CODE) * n_lanes + l] = COMPLETED
        S[(L_STAGE_LEFT) * n_lanes + l] = 0.0
        for j in range(nu):
            S[(L_U0 + j) * n_lanes + l] = S[(at.u + j) * n_lanes + l]
    else:  # a stage's failure ends the step there (read first, stored always: no masked stores)
        stage_code, stage_left = S[(L_STAGE_CODE) * n_lanes + l], S[(L_STAGE_LEFT) * n_lanes + l]
        going = stage_code == COMPLETED
        S[(L_STAGE_LEFT) * n_lanes + l] = (stage_left if inside else 1.0) if going else stage_left
        S[(L_STAGE_CODE) * n_lanes + l] = code if going else stage_code
    if not use_rk4:
        for k in range(nx):
            S[(at.x + k) * n_lanes + l] = S[(L_XX + k) * n_lanes + l] + dt * S[(L_DX + k) * n_lanes + l]
    elif stage == 3:
        for k in range(nx):
            S[(at.x + k) * n_lanes + l] = S[(L_XX + k) * n_lanes + l] + dt / 6.0 * (S[(L_KS + k) * n_lanes + l] + S[(L_DX + k) * n_lanes + l])
    else:
        for k in range(nx):
            S[(L_KS + k) * n_lanes + l] = (S[(L_KS + k) * n_lanes + l] if stage > 0 else 0.0) + weight * S[(L_DX + k) * n_lanes + l]
            S[(at.x + k) * n_lanes + l] = S[(L_XX + k) * n_lanes + l] + h * S[(L_DX + k) * n_lanes + l]

@numba.njit(cache=cache, fastmath=fastmath, error_model="numpy")
def lane_stages(S, stage, dt, limit):
    # stage ``stage`` of every lane's sample (Euler: stage 0 only): the derivative at x (stage 0:
    # the sample's state xx; its torques and running cost kept), k summed into ks, the next
    # stage's state (after the last: the next sample's) into x. A function of its own, compiled
    # (and vectorised over the lanes) apart from lane_chunk's bookkeeping.
    # one loop per (integrator, stage), each with them as constants: a loop testing them per
    # lane would be vectorised with masked loads and stores (slow on AVX2), not unswitched
    if not lane_rk4:  # a constant: the other integrator's loops are not compiled
        for l in range(n_lanes):
            lane_stage(S, l, 0, False, dt, 0.5 * dt, 1.0, limit)
    elif stage == 0:
        for l in range(n_lanes):
            lane_stage(S, l, 0, True, dt, 0.5 * dt, 1.0, limit)
    elif stage == 1:
        for l in range(n_lanes):
            lane_stage(S, l, 1, True, dt, 0.5 * dt, 2.0, limit)
    elif stage == 2:
        for l in range(n_lanes):
            lane_stage(S, l, 2, True, dt, dt, 2.0, limit)
    else:
        for l in range(n_lanes):
            lane_stage(S, l, 3, True, dt, 0.5 * dt, 1.0, limit)
    if stage == 0:  # the running cost at the sample, in a loop of its own: it reads the pose the
        for l in range(n_lanes):  # dynamics left from memory, as the one-design kernel does
            lane_cost(S, at, S[(L_TIME) * n_lanes + l], l)

@numba.njit(cache=cache, fastmath=fastmath, error_model="numpy")
def lane_commit(S, dt, n_steps, u_max, tol):
    # every lane's sample after its stages, in the one-design kernel's order of checks (peaks,
    # samples, cost, stage failures, the next state), or handed off with nothing committed;
    # without branches, so that it vectorises. Returns how many lanes ended. A value kept or replaced
    # (state, peaks, sample, code) goes to the commit rows first, then is copied back: stored in place,
    # the kept case would be a no-op store that LLVM drops, leaving a masked store (slow on AVX2).
    ended = 0
    for l in range(n_lanes):
        live = S[L_ROW * n_lanes + l] >= 0.0
        i = S[L_STEP * n_lanes + l]
        code = S[L_FIRST_CODE * n_lanes + l]
        idle_code = S[L_CODE * n_lanes + l]
        last = i == n_steps
        cost_ok = True
        for c in range(nc):
            cost_ok = cost_ok & (abs(S[(L_ACC + c) * n_lanes + l] + S[(at.cost + c) * n_lanes + l] * dt) < np.inf)
        handed = live & ((S[L_HANDED * n_lanes + l] > 0.5)
                         | ((code == COMPLETED) & (not last) & cost_ok & (S[L_STAGE_LEFT * n_lanes + l] > 0.5)))
        ok = live & (not handed) & (code == COMPLETED)
        for j in range(nu):
            v = S[(L_U0 + j) * n_lanes + l]
            a = abs(v)
            peak_j, peak_u_j = S[(L_PEAK + j) * n_lanes + l], S[(L_PEAK_U + j) * n_lanes + l]
            higher = ok & (a > peak_j)
            S[(L_COMMIT + nx + j) * n_lanes + l] = a if higher else peak_j
            S[(L_COMMIT + nx + nu + j) * n_lanes + l] = v if higher else peak_u_j
            over = ok & (a > u_max[j])
            S[(L_EXCESS + j) * n_lanes + l] += relative_excess(a, u_max[j]) if over else 0.0
        going = ok & (not last)
        adding = going | (ok & last & final_cost)  # final_cost: a compile-time constant
        for c in range(nc):
            S[(L_ACC + c) * n_lanes + l] += S[(at.cost + c) * n_lanes + l] * dt if adding else 0.0
        stage_code = S[L_STAGE_CODE * n_lanes + l]
        later = DIVERGED if not cost_ok else stage_code
        move = going & (later == COMPLETED)
        diverged = False
        for k in range(nx):
            x, xx = S[(at.x + k) * n_lanes + l], S[(L_XX + k) * n_lanes + l]
            S[(L_COMMIT + k) * n_lanes + l] = x if move else xx
            diverged = diverged | (not (abs(x) < tol))
        later = DIVERGED if (move & diverged) else later
        code = ((DIVERGED if (final_cost and not cost_ok) else COMPLETED) if last else later) if ok else code
        code = _HANDED_OFF if handed else code
        S[(L_COMMIT + nx + 2 * nu) * n_lanes + l] = i + 1.0 if ok else i
        S[(L_COMMIT + nx + 2 * nu + 1) * n_lanes + l] = code if live else idle_code
        ended += 1 if live & ((code != COMPLETED) | (ok & last)) else 0
    for l in range(n_lanes):
        for k in range(nx):
            S[(L_XX + k) * n_lanes + l] = S[(L_COMMIT + k) * n_lanes + l]
        for j in range(2 * nu):  # peak, then peak_u
            S[(L_PEAK + j) * n_lanes + l] = S[(L_COMMIT + nx + j) * n_lanes + l]
        for k in range(2):  # step, then code
            S[(L_STEP + k) * n_lanes + l] = S[(L_COMMIT + nx + 2 * nu + k) * n_lanes + l]
    return ended

@numba.njit(cache=cache, fastmath=fastmath, error_model="numpy")
def lane_chunk(thetas, x0, lo, hi, tables, dt, n_steps, u_max, tol, limit,
               costs, status, peak, excess, samples, peak_u):
    # rows lo..hi-1 through n_lanes lanes: entry l of each row of the flat lane buffer S is
    # lane l, which takes the chunk's next design when its own ends
    tab_r, tab_dr, tab_ok = tables
    sub = 2 if lane_rk4 else 1
    n_stages = 4 if lane_rk4 else 1
    S = np.empty(L_ROWS * n_lanes)
    for k in range(L_ROWS * n_lanes):
        S[k] = 0.0
    for l in range(n_lanes):
        S[L_ROW * n_lanes + l] = -1.0
        S[L_CODE * n_lanes + l] = INVALID_DESIGN  # an idle lane reads as ended
    theta_n, work_n = np.empty(n_theta), np.zeros(nw)
    following, ended = lo, n_lanes
    while True:
        if ended > 0:
            live = 0
            for l in range(n_lanes):
                code = int(S[L_CODE * n_lanes + l])
                step = int(S[L_STEP * n_lanes + l])
                if code != COMPLETED or step > n_steps:  # ended: write its row, take the next
                    n = int(S[L_ROW * n_lanes + l])
                    if n >= 0:
                        status[n] = code
                        samples[n] = step
                        for c in range(nc):
                            costs[n, c] = S[(L_ACC + c) * n_lanes + l]
                        for j in range(nu):
                            peak[n, j] = S[(L_PEAK + j) * n_lanes + l]
                            peak_u[n, j] = S[(L_PEAK_U + j) * n_lanes + l]
                            excess[n, j] = S[(L_EXCESS + j) * n_lanes + l]
                        if code == _HANDED_OFF:
                            for k in range(nx):
                                x0[n, k] = S[(L_XX + k) * n_lanes + l]
                    for k in range(L_ROWS):
                        S[k * n_lanes + l] = 0.0  # an idle lane steps a harmless state
                    S[L_ROW * n_lanes + l] = -1.0
                    S[L_CODE * n_lanes + l] = INVALID_DESIGN
                    while following < hi and S[L_ROW * n_lanes + l] < 0.0:
                        n = following
                        following += 1
                        for c in range(nc):
                            costs[n, c] = 0.0
                        for j in range(nu):
                            peak[n, j] = peak_u[n, j] = excess[n, j] = 0.0
                        finite = True
                        for p in range(n_theta):
                            theta_n[p] = thetas[n, p]
                            finite = finite and np.isfinite(theta_n[p])
                        if not finite:
                            status[n], samples[n] = INVALID_DESIGN, 0
                            continue
                        S[L_ROW * n_lanes + l] = n
                        S[L_CODE * n_lanes + l] = COMPLETED
                        prepare(theta_n, work_n)
                        for p in range(n_theta):
                            S[(at.theta + p) * n_lanes + l] = theta_n[p]
                        for k in range(nw):
                            S[(at.work + k) * n_lanes + l] = work_n[k]
                        for k in range(nx):
                            S[(L_XX + k) * n_lanes + l] = x0[n, k]
                        if lane_ref and lane_rk4:  # the first sample's reference (then stage 3's)
                            ok = lane_reference(S, at, 0.0, l)
                            S[L_REF_OK * n_lanes + l] = 1.0 if ok else 0.0
                if S[L_ROW * n_lanes + l] >= 0.0:
                    live += 1
            if live == 0:
                return
        for stage in range(n_stages):
            row_offset = (stage + 1) // 2  # RK4 stages at t_i, t_i + dt/2 (twice), t_i + dt
            for l in range(n_lanes):  # each lane's reference row (a gather, not vectorised)
                step = int(S[L_STEP * n_lanes + l])
                if not lane_ref:  # else the lane part evaluates it in lane_stage, vectorised
                    row = min(sub * step + row_offset, sub * n_steps)
                    for k in range(ny):
                        S[(at.r + k) * n_lanes + l] = tab_r[row, k]
                        S[(at.dr + k) * n_lanes + l] = tab_dr[row, k]
                    S[L_REF_OK * n_lanes + l] = 1.0 if tab_ok[row] else 0.0
                S[L_TIME * n_lanes + l] = step * dt
            lane_stages(S, stage, dt, limit)
        ended = lane_commit(S, dt, n_steps, u_max, tol)

@numba.njit(cache=cache, parallel=True, fastmath=fastmath)
def lane_kernel(thetas, x0, dt, n_steps, use_rk4, u_max, tol, limit, costs, status, peak, excess, samples, peak_u,
                n_threads):
    # the rows in one chunk per thread (n_threads: numba's thread count, from the caller, as
    # reading it here would keep numba from caching the kernel), each through lane_chunk. A row
    # handed off (status _HANDED_OFF) leaves its state in x0[n], its next sample in samples[n]
    # and its accumulators so far.
    if use_rk4 != lane_rk4:
        raise ValueError("this lane kernel was rendered for the other integrator")
    N = thetas.shape[0]
    tables = tabulate(thetas, dt, n_steps, 2 if lane_rk4 else 1)
    n_chunks = min(n_threads, (N + n_lanes - 1) // n_lanes)
    for chunk in numba.prange(n_chunks):
        lane_chunk(thetas, x0, chunk * N // n_chunks, (chunk + 1) * N // n_chunks, tables, dt, n_steps,
                   u_max, tol, limit, costs, status, peak, excess, samples, peak_u)
