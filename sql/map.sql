-- The magnetic map of a track network (CONTRACT §8, §11) from a dataset of
-- `msas-analyze place`: the same aggregation as `msas-analyze map`, in plain SQL that DuckDB,
-- DataFusion, Spark SQL and Trino run unchanged. It reads two relations, which the few lines
-- run before it name (docs/analysis.md shows them for each engine):
--
--   placed  DATASET/placed/recording=NAME/*.parquet  (with the partition's `recording`)
--   runs    DATASET/runs/recording=NAME/*.parquet
--
-- It is a script of statements, each ended by a semicolon at the end of a line: views for
-- what is read once, tables (CREATE TABLE … AS) for the stages later ones read several
-- times, so that no engine computes a stage twice. Its result is the table `map_cells`, its
-- rows told apart by `kind`:
--
--   sensor  the map's sensors: `sensor`, `cell` its place in the cells' order, `value` its
--           element's lateral position, m
--   cell    per `track_id`, `cell` (0.25 m from the track's start) and `sensor`: `mean_ut`,
--           the mean norm over the runs, `spread_ut`, the run-to-run spread of its fine
--           structure (NULL with one run), `runs`
--   step    per `track_id` and `cell` (here a 10 m step): `value`, how far the map's cells
--           may lie from their true place, m (its placement σ; 0 where not given)
--   run     per run (`recording`, `path`, `fixes`, `matched_fixes`, `samples_placed`,
--           `calibration`) and track it covered (`track_id`, NULL for none): `value`, the
--           metres covered
--
-- which, written as Parquet, `msas-analyze map --cells CELLS.parquet --tracks tracks.geojson
-- -o MAPDIR` turns into the map folder. Every object it makes is named `map_…`. The steps,
-- each the one of `map` (crates/msas-analyze/src/network/map.rs):
--
-- 1. every sample counted for the map sensor it stands for: a run against a track's
--    direction sees the array mirrored, its element at lateral y mapped as the element at −y
--    of the same family (the map's sensors are those of the recording whose name sorts
--    first); each run's mean norm per cell, gaps of up to 2 m interpolated;
-- 2. each run's fine structure, the norm minus its centred 25 m moving mean;
-- 3. co-registration: every 10 m, each run's fine structure summed over the PNI sensors is
--    shifted by up to ±6 m against the mean of the other runs over 40 m, the least squared
--    difference refined by a parabola; each run is then moved onto the runs' mean place
--    (its shift times (m − 1)/m, averaged over ±60 m) by linear interpolation;
-- 4. per cell and sensor the mean over the runs and the spread of their fine structure;
-- 5. the placement σ: the runs' measured disagreement pooled with the IMU's own σ where it
--    bridged the survey (worth two runs).

-- Small numbers: the gap cells filled, the steps a cell's window reaches, the ±60 m of
-- smoothing, the shifts tried in cells (0 is −6 m, 24 none, 48 +6 m).
CREATE VIEW map_digit AS
SELECT d FROM (VALUES (0), (1), (2), (3), (4), (5), (6), (7), (8), (9)) AS t (d);

CREATE VIEW map_near3 AS SELECT d - 3 AS o FROM map_digit WHERE d <= 6;

CREATE VIEW map_near6 AS
SELECT 10 * a.d + b.d - 6 AS o FROM map_digit a CROSS JOIN map_digit b
WHERE 10 * a.d + b.d <= 12;

-- 1. The map's sensors, each with the one it stands for against the track's direction.
CREATE TABLE map_sensor AS
SELECT s.sensor, s.sensor_index, s.family, s.lateral_m, MIN(m.sensor_index) AS against_index
FROM runs s
LEFT JOIN runs m
    ON m.recording = s.recording AND m.family = s.family
    AND ABS(m.lateral_m + s.lateral_m) < 0.02
WHERE s.recording = (SELECT MIN(recording) FROM runs)
GROUP BY s.sensor, s.sensor_index, s.family, s.lateral_m;

CREATE VIEW map_counted AS
SELECT recording, track_id, track_cells, along_m, norm_ut, bridge_sigma_m, s, cell
FROM (
    SELECT p.recording, p.track_id, p.track_cells, p.along_m, p.norm_ut, p.bridge_sigma_m,
        CASE WHEN p.direction > 0 THEN m.sensor_index ELSE m.against_index END AS s,
        CASE WHEN p.along_m <= 0 THEN 0
            ELSE CAST(FLOOR(p.along_m / 0.25 + 0.5) AS BIGINT) END AS cell
    FROM placed p
    JOIN map_sensor m ON m.sensor = p.sensor
) x
WHERE s IS NOT NULL AND cell < track_cells;

-- Each run's mean norm per cell, short gaps filled, and its fine structure (NULL where its
-- window, cut short at the track's ends, lacks a cell).
CREATE TABLE map_profile AS
WITH cell_mean AS (
    SELECT recording, track_id, track_cells, s, cell, AVG(norm_ut) AS v
    FROM map_counted
    GROUP BY recording, track_id, track_cells, s, cell
),
with_next AS (
    SELECT recording, track_id, track_cells, s, cell, v,
        LEAD(cell) OVER (PARTITION BY recording, track_id, s ORDER BY cell) AS cell_b,
        LEAD(v) OVER (PARTITION BY recording, track_id, s ORDER BY cell) AS v_b
    FROM cell_mean
),
filled AS (
    SELECT recording, track_id, track_cells, s, cell, v FROM cell_mean
    UNION ALL
    SELECT n.recording, n.track_id, n.track_cells, n.s, n.cell + g.d,
        n.v + CAST(g.d AS DOUBLE) / CAST(n.cell_b - n.cell AS DOUBLE) * (n.v_b - n.v)
    FROM with_next n
    JOIN map_digit g ON g.d >= 1 AND g.d < n.cell_b - n.cell
    WHERE n.cell_b - n.cell <= 9
),
-- 2. The fine structure.
windowed AS (
    SELECT recording, track_id, track_cells, s, cell, v,
        v - AVG(v) OVER (PARTITION BY recording, track_id, s ORDER BY cell
            RANGE BETWEEN 50 PRECEDING AND 50 FOLLOWING) AS d,
        COUNT(*) OVER (PARTITION BY recording, track_id, s ORDER BY cell
            RANGE BETWEEN 50 PRECEDING AND 50 FOLLOWING) AS n
    FROM filled
)
SELECT recording, track_id, track_cells, s, cell, v,
    CASE WHEN n = (CASE WHEN cell + 50 > track_cells - 1 THEN track_cells - 1 ELSE cell + 50 END)
        - (CASE WHEN cell < 50 THEN 0 ELSE cell - 50 END) + 1 THEN d END AS d
FROM windowed;

-- The runs that give a track cells: those with any fine structure on it.
CREATE TABLE map_track_run AS
SELECT DISTINCT recording, track_id, track_cells FROM map_profile WHERE d IS NOT NULL;

-- 3. Co-registration: each run's fine structure summed over the PNI sensors, and the mean
-- of the other runs' as its reference (NULL where none).
CREATE TABLE map_align AS
SELECT d.recording, d.track_id, d.track_cells, d.cell, SUM(d.d) AS a
FROM map_profile d
JOIN map_sensor m ON m.sensor_index = d.s AND m.family = 'pni'
CROSS JOIN (SELECT COUNT(*) AS n FROM map_sensor WHERE family = 'pni') pni
WHERE d.d IS NOT NULL
GROUP BY d.recording, d.track_id, d.track_cells, d.cell
HAVING COUNT(*) = MAX(pni.n);

CREATE TABLE map_reference AS
WITH total AS (
    SELECT track_id, cell, SUM(a) AS sum_a, COUNT(*) AS n FROM map_align GROUP BY track_id, cell
)
SELECT r.recording, r.track_id, t.cell,
    CASE WHEN a.a IS NULL THEN t.sum_a / t.n
        WHEN t.n > 1 THEN (t.sum_a - a.a) / (t.n - 1) END AS ref
FROM map_track_run r
JOIN total t ON t.track_id = r.track_id
LEFT JOIN map_align a
    ON a.recording = r.recording AND a.track_id = r.track_id AND a.cell = t.cell;

-- Step k's window: its own cells 40k ± 80 and the reference's 40k ± 104, all on the track
-- and all known; the shift of least squared difference, refined by a parabola. The run's
-- content at x is the others' at x + shift_m (none at the search's edge).
CREATE TABLE map_run_shift AS
WITH own_window AS (
    SELECT recording, track_id, cell, a, k
    FROM (
        SELECT a.recording, a.track_id, a.track_cells, a.cell, a.a,
            CAST(FLOOR(a.cell / 40.0) AS BIGINT) + o.o AS k
        FROM map_align a CROSS JOIN map_near3 o
    ) x
    WHERE ABS(cell - 40 * k) <= 80 AND 40 * k - 104 >= 0 AND 40 * k + 104 < track_cells
),
ref_window AS (
    SELECT recording, track_id, k, COUNT(*) AS n
    FROM (
        SELECT r.recording, r.track_id, r.cell, CAST(FLOOR(r.cell / 40.0) AS BIGINT) + o.o AS k
        FROM map_reference r CROSS JOIN map_near3 o
        WHERE r.ref IS NOT NULL
    ) x
    WHERE ABS(cell - 40 * k) <= 104
    GROUP BY recording, track_id, k
),
full_step AS (
    SELECT o.recording, o.track_id, o.k
    FROM (
        SELECT recording, track_id, k, COUNT(*) AS n FROM own_window
        GROUP BY recording, track_id, k
    ) o
    JOIN ref_window r ON r.recording = o.recording AND r.track_id = o.track_id AND r.k = o.k
    WHERE o.n = 161 AND r.n = 209
),
shift_cell AS (
    SELECT 10 * a.d + b.d AS d FROM map_digit a CROSS JOIN map_digit b
    WHERE 10 * a.d + b.d <= 48
),
shifted AS (
    SELECT o.recording, o.track_id, o.k, o.a, sh.d, o.cell + sh.d - 24 AS ref_cell
    FROM own_window o
    JOIN full_step f ON f.recording = o.recording AND f.track_id = o.track_id AND f.k = o.k
    CROSS JOIN shift_cell sh
),
cost AS (
    SELECT o.recording, o.track_id, o.k, o.d, SUM((o.a - r.ref) * (o.a - r.ref)) AS cost
    FROM shifted o
    JOIN map_reference r
        ON r.recording = o.recording AND r.track_id = o.track_id AND r.cell = o.ref_cell
    GROUP BY o.recording, o.track_id, o.k, o.d
),
ranked AS (
    SELECT recording, track_id, k, d, cost,
        LAG(cost) OVER (PARTITION BY recording, track_id, k ORDER BY d) AS cost_before,
        LEAD(cost) OVER (PARTITION BY recording, track_id, k ORDER BY d) AS cost_after,
        ROW_NUMBER() OVER (PARTITION BY recording, track_id, k ORDER BY cost, d) AS place
    FROM cost
)
SELECT recording, track_id, k,
    (d + CASE WHEN cost_before - 2 * cost + cost_after > 0
            THEN 0.5 * (cost_before - cost_after) / (cost_before - 2 * cost + cost_after)
            ELSE 0 END - 24) * 0.25 AS shift_m
FROM ranked
WHERE place = 1 AND d > 0 AND d < 48;

-- Each run's way onto the runs' mean place at each step: its shift times (m − 1)/m,
-- averaged over ±60 m.
CREATE TABLE map_coreg AS
WITH aligned AS (SELECT track_id, k, COUNT(*) AS m FROM map_run_shift GROUP BY track_id, k),
to_mean AS (
    SELECT s.recording, s.track_id, s.k, s.shift_m * (a.m - 1) / a.m AS v
    FROM map_run_shift s
    JOIN aligned a ON a.track_id = s.track_id AND a.k = s.k
    WHERE a.m >= 2
)
SELECT t.recording, t.track_id, t.k + o.o AS k, AVG(t.v) AS shift_m
FROM to_mean t CROSS JOIN map_near6 o
GROUP BY t.recording, t.track_id, t.k + o.o;

-- The shift at each cell a run's moved profile may reach (near each of its cells moved by
-- the shift there), interpolated between its steps (0 where none is known), and the cell
-- it takes its value from.
CREATE TABLE map_target AS
WITH run_cell AS (
    SELECT DISTINCT p.recording, p.track_id, p.track_cells, p.cell
    FROM map_profile p
    JOIN map_track_run r ON r.recording = p.recording AND r.track_id = p.track_id
),
run_cell_step AS (
    SELECT recording, track_id, track_cells, cell, k0,
        CASE WHEN k0 + 1 > CAST(FLOOR((track_cells - 1) / 40.0) AS BIGINT) THEN k0
            ELSE k0 + 1 END AS k1
    FROM (
        SELECT recording, track_id, track_cells, cell,
            CAST(FLOOR(cell / 40.0) AS BIGINT) AS k0
        FROM run_cell
    ) x
),
run_cell_shift AS (
    SELECT c.recording, c.track_id, c.track_cells, c.cell,
        COALESCE(a.shift_m, 0) + (c.cell / 40.0 - FLOOR(c.cell / 40.0))
            * (COALESCE(b.shift_m, 0) - COALESCE(a.shift_m, 0)) AS shift_m
    FROM run_cell_step c
    LEFT JOIN map_coreg a ON a.recording = c.recording AND a.track_id = c.track_id
        AND a.k = c.k0
    LEFT JOIN map_coreg b ON b.recording = c.recording AND b.track_id = c.track_id
        AND b.k = c.k1
),
target AS (
    SELECT DISTINCT recording, track_id, track_cells, cell
    FROM (
        SELECT c.recording, c.track_id, c.track_cells,
            c.cell + CAST(FLOOR(c.shift_m / 0.25) AS BIGINT) + o.o AS cell
        FROM run_cell_shift c CROSS JOIN map_near3 o
    ) x
    WHERE cell >= 0 AND cell < track_cells
),
target_step AS (
    SELECT recording, track_id, track_cells, cell, k0,
        CASE WHEN k0 + 1 > CAST(FLOOR((track_cells - 1) / 40.0) AS BIGINT) THEN k0
            ELSE k0 + 1 END AS k1
    FROM (
        SELECT recording, track_id, track_cells, cell,
            CAST(FLOOR(cell / 40.0) AS BIGINT) AS k0
        FROM target
    ) x
),
target_shift AS (
    SELECT c.recording, c.track_id, c.track_cells, c.cell,
        COALESCE(a.shift_m, 0) + (c.cell / 40.0 - FLOOR(c.cell / 40.0))
            * (COALESCE(b.shift_m, 0) - COALESCE(a.shift_m, 0)) AS shift_m
    FROM target_step c
    LEFT JOIN map_coreg a ON a.recording = c.recording AND a.track_id = c.track_id
        AND a.k = c.k0
    LEFT JOIN map_coreg b ON b.recording = c.recording AND b.track_id = c.track_id
        AND b.k = c.k1
)
SELECT recording, track_id, track_cells, cell, shift_m,
    CAST(FLOOR(cell - shift_m / 0.25) AS BIGINT) AS j,
    CAST(FLOOR(cell - shift_m / 0.25) AS BIGINT) + 1 AS j1,
    (cell - shift_m / 0.25) - FLOOR(cell - shift_m / 0.25) AS g
FROM target_shift;

-- Each run's profile moved: read at its cell where the shift is 0, else interpolated.
CREATE TABLE map_moved AS
SELECT t.recording, t.track_id, t.track_cells, p.s, t.cell, p.v
FROM map_target t
JOIN map_profile p ON p.recording = t.recording AND p.track_id = t.track_id AND p.cell = t.cell
WHERE t.shift_m = 0
UNION ALL
SELECT t.recording, t.track_id, t.track_cells, p0.s, t.cell, p0.v * (1 - t.g) + p1.v * t.g
FROM map_target t
JOIN map_profile p0 ON p0.recording = t.recording AND p0.track_id = t.track_id AND p0.cell = t.j
JOIN map_profile p1 ON p1.recording = t.recording AND p1.track_id = t.track_id
    AND p1.cell = t.j1 AND p1.s = p0.s
WHERE t.shift_m <> 0 AND t.j >= 0 AND t.j1 < t.track_cells;

-- 4. The moved profiles' fine structure, and per cell and sensor the mean over the runs and
-- the spread of their fine structure.
CREATE TABLE map_cell_stat AS
WITH windowed AS (
    SELECT track_id, track_cells, s, cell, v,
        v - AVG(v) OVER (PARTITION BY recording, track_id, s ORDER BY cell
            RANGE BETWEEN 50 PRECEDING AND 50 FOLLOWING) AS d,
        COUNT(*) OVER (PARTITION BY recording, track_id, s ORDER BY cell
            RANGE BETWEEN 50 PRECEDING AND 50 FOLLOWING) AS n
    FROM map_moved
)
SELECT track_id, cell, s, COUNT(*) AS n, SUM(v) AS sum_v, SUM(d) AS sum_d, SUM(d * d) AS sum_d2
FROM windowed
WHERE n = (CASE WHEN cell + 50 > track_cells - 1 THEN track_cells - 1 ELSE cell + 50 END)
    - (CASE WHEN cell < 50 THEN 0 ELSE cell - 50 END) + 1
GROUP BY track_id, cell, s;

-- 5. The placement σ: where the survey was bridged by the IMU, the largest σ of each run's
-- placement per step (the samples of the map's first sensor), its mean square over the
-- runs; the runs' measured disagreement, averaged over ±60 m; the two pooled.
CREATE TABLE map_placement AS
WITH track_step AS (
    SELECT DISTINCT track_id, CAST(FLOOR((track_cells - 1) / 40.0) AS BIGINT) + 1 AS steps
    FROM map_track_run
),
bridge AS (
    SELECT recording, track_id, k, MAX(bridge_sigma_m) AS g
    FROM (
        SELECT c.recording, c.track_id, c.bridge_sigma_m,
            CASE WHEN c.along_m <= 0 THEN 0
                ELSE CAST(FLOOR(c.along_m / 10 + 0.5) AS BIGINT) END AS k
        FROM map_counted c
        JOIN map_track_run r ON r.recording = c.recording AND r.track_id = c.track_id
        WHERE c.s = 0 AND c.bridge_sigma_m IS NOT NULL
    ) x
    GROUP BY recording, track_id, k
),
modelled AS (
    SELECT track_id, k, SUM(g * g) / COUNT(*) AS model, COUNT(*) AS n
    FROM bridge GROUP BY track_id, k
),
measured AS (
    SELECT track_id, k,
        SUM(shift_m * shift_m) / COUNT(*) * (COUNT(*) - 1) / COUNT(*) AS spread,
        COUNT(*) AS m
    FROM map_run_shift
    GROUP BY track_id, k
    HAVING COUNT(*) >= 2
),
smoothed AS (
    SELECT m.track_id, m.k + o.o AS k, AVG(m.spread) AS data, AVG(CAST(m.m AS DOUBLE)) AS runs
    FROM measured m CROSS JOIN map_near6 o
    GROUP BY m.track_id, m.k + o.o
),
step_known AS (
    SELECT track_id, k FROM smoothed
    UNION
    SELECT track_id, k FROM modelled
)
SELECT s.track_id, s.k,
    SQRT(CASE
        WHEN md.model IS NOT NULL AND sm.data IS NOT NULL THEN
            (CASE WHEN (2 * md.model + (sm.runs - 1) * sm.data) / (2 + (sm.runs - 1)) > sm.data
                THEN (2 * md.model + (sm.runs - 1) * sm.data) / (2 + (sm.runs - 1))
                ELSE sm.data END) / sm.runs
        WHEN sm.data IS NOT NULL THEN sm.data / sm.runs
        WHEN md.model IS NOT NULL THEN md.model / md.n
        ELSE 0 END) AS sigma_m
FROM step_known s
JOIN track_step t ON t.track_id = s.track_id
LEFT JOIN smoothed sm ON sm.track_id = s.track_id AND sm.k = s.k
LEFT JOIN modelled md ON md.track_id = s.track_id AND md.k = s.k
WHERE s.k >= 0 AND s.k < t.steps;

-- The runs: their facts, the samples counted and the metres of each track they covered.
CREATE TABLE map_run AS
WITH run_fact AS (
    SELECT DISTINCT recording, path, fixes, matched_fixes, calibration FROM runs
),
run_samples AS (SELECT recording, COUNT(*) AS samples FROM map_counted GROUP BY recording),
run_cover AS (
    SELECT recording, track_id, MAX(n) * 0.25 AS covered_m
    FROM (
        SELECT recording, track_id, s, COUNT(*) AS n FROM map_profile
        WHERE d IS NOT NULL
        GROUP BY recording, track_id, s
    ) x
    GROUP BY recording, track_id
)
SELECT f.recording, f.path, f.fixes, f.matched_fixes, COALESCE(n.samples, 0) AS samples,
    f.calibration, c.track_id, c.covered_m
FROM run_fact f
LEFT JOIN run_cover c ON c.recording = f.recording
LEFT JOIN run_samples n ON n.recording = f.recording;

-- The result.
CREATE TABLE map_cells AS
SELECT 'sensor' AS kind, NULL AS track_id, sensor_index AS cell, sensor,
    CAST(NULL AS DOUBLE) AS mean_ut, CAST(NULL AS DOUBLE) AS spread_ut,
    CAST(NULL AS BIGINT) AS runs, lateral_m AS value,
    NULL AS recording, NULL AS path,
    CAST(NULL AS BIGINT) AS fixes, CAST(NULL AS BIGINT) AS matched_fixes,
    CAST(NULL AS BIGINT) AS samples_placed, NULL AS calibration
FROM map_sensor
UNION ALL
SELECT 'cell', c.track_id, c.cell, m.sensor, c.sum_v / c.n,
    CASE WHEN c.n >= 2 THEN SQRT(
        CASE WHEN c.sum_d2 / c.n - (c.sum_d / c.n) * (c.sum_d / c.n) > 0
            THEN c.sum_d2 / c.n - (c.sum_d / c.n) * (c.sum_d / c.n) ELSE 0 END
        * c.n / (c.n - 1)) END,
    c.n, NULL, NULL, NULL, NULL, NULL, NULL, NULL
FROM map_cell_stat c
JOIN map_sensor m ON m.sensor_index = c.s
UNION ALL
SELECT 'step', track_id, k, NULL, NULL, NULL, NULL, sigma_m,
    NULL, NULL, NULL, NULL, NULL, NULL
FROM map_placement
UNION ALL
SELECT 'run', track_id, NULL, NULL, NULL, NULL, NULL, covered_m,
    recording, path, fixes, matched_fixes, samples, calibration
FROM map_run;
