-- wrk script for benchmarks/bench_service.py: POST /v1/route, cycling through prepared bodies.
--
--   wrk -t1 -c16 -d60s --latency -s benchmarks/service_mix.lua http://127.0.0.1:PORT \
--       -- BODIES_FILE [START]
--
--   SERVICE_MIX_RATE=1000 wrk -t1 -c32 -d30s --latency -s benchmarks/service_mix.lua \
--       http://127.0.0.1:PORT -- BODIES_FILE
--
-- BODIES_FILE holds one JSON request body a line (JSON has no raw newlines). START (default 0)
-- is where the cycle begins. $SERVICE_MIX_RATE (requests/s of each wrk thread; unset: none)
-- paces the requests: the k-th is sent no sooner than k / RATE s after the first, on whichever
-- connection is free, so that the load offered is RATE whatever the latency (wrk alone sends
-- the next request the moment the last is answered, and its latency then grows with the
-- connections). It is read from the environment because wrk asks whether the script paces
-- (defines delay()) before it passes the script its arguments. Every request is formatted once, in init, so request() only picks
-- the next one. An argument "GET:<path>" instead (e.g. "GET:/healthz") makes every request a
-- GET of that path: the baseline, measured by the same script. done() prints one machine-readable line, "bench_service: {...}", that the
-- Python script reads next to wrk's own report.

local ffi = require("ffi")
ffi.cdef [[
typedef struct { long tv_sec; long tv_nsec; } bench_timespec;
int clock_gettime(int clock, bench_timespec *ts);
]]
local CLOCK_MONOTONIC = 1
local ts = ffi.new("bench_timespec")

local function now_ms()
  ffi.C.clock_gettime(CLOCK_MONOTONIC, ts)
  return tonumber(ts.tv_sec) * 1000 + tonumber(ts.tv_nsec) / 1e6
end

local requests = {}
local n, i = 0, 0
local rate = tonumber(os.getenv("SERVICE_MIX_RATE") or "0") or 0

function init(args)
  local path = args[1]
  if not path then
    error("service_mix.lua: give the bodies file after --")
  end
  if path:sub(1, 4) == "GET:" then
    requests[1] = wrk.format("GET", path:sub(5), {["Accept"] = "application/json"})
    n = 1
    return
  end
  local headers = {["Content-Type"] = "application/json", ["Accept"] = "application/json"}
  for line in io.lines(path) do
    if #line > 0 then
      n = n + 1
      requests[n] = wrk.format("POST", "/v1/route", headers, line)
    end
  end
  if n == 0 then
    error("service_mix.lua: no bodies in " .. path)
  end
  i = (tonumber(args[2] or "0") or 0) % n
end

if rate > 0 then
  local period_ms, next_ms = 1000 / rate, nil

  function delay()
    local t = now_ms()
    next_ms = (next_ms or t) + period_ms
    return math.max(0, next_ms - period_ms - t)
  end
end

function request()
  i = i % n + 1
  return requests[i]
end

function done(summary, latency, _)
  local e = summary.errors
  io.write(string.format(
    'bench_service: {"requests": %d, "duration_us": %d, "bytes": %d, ' ..
    '"connect": %d, "read": %d, "write": %d, "status": %d, "timeout": %d, ' ..
    '"p50_us": %d, "p90_us": %d, "p99_us": %d, "p999_us": %d, "max_us": %d, ' ..
    '"mean_us": %.1f}\n',
    summary.requests, summary.duration, summary.bytes,
    e.connect, e.read, e.write, e.status, e.timeout,
    latency:percentile(50), latency:percentile(90), latency:percentile(99),
    latency:percentile(99.9), latency.max, latency.mean))
end
