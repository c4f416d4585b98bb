"""sql/map.sql run by DuckDB, DataFusion or Spark SQL on a dataset of `msas-analyze place`,
its result `map_cells` written as Parquet by the engine's own writer: what the
interoperability tests check and what `cargo xtask bench place` times. Each engine is given
the few lines it needs to read the Hive-partitioned dataset (docs/analysis.md shows them),
then the script's statements as they are.

    python interop/map_sql.py duckdb|datafusion|spark DATASET OUT
"""

import pathlib
import re
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
MAP_SQL = (ROOT / "sql" / "map.sql").read_text()


def statements(script=MAP_SQL):
    """The script's statements: each ends with a semicolon at the end of a line."""
    out = []
    for text in re.split(r";[ \t]*$", script, flags=re.M):
        code = [line for line in text.splitlines() if line.strip() and not line.strip().startswith("--")]
        if code:
            out.append(text)
    return out


def duckdb_cells(dataset, out, script=MAP_SQL):
    """DuckDB: the dataset's two tables as views over its Hive-partitioned Parquet, the
    script, and `map_cells` written by DuckDB's own Parquet writer."""
    import duckdb

    con = duckdb.connect()
    # What exceeds DuckDB's memory limit (80 % of the machine's) spills beside the output.
    con.execute(f"SET temp_directory = '{pathlib.Path(out).parent / 'duckdb-spill'}'")
    for table in ("placed", "runs"):
        con.execute(f"CREATE VIEW {table} AS SELECT * FROM read_parquet("
                    f"'{dataset}/{table}/*/*.parquet', hive_partitioning = true)")
    for statement in statements(script):
        con.execute(statement)
    con.execute(f"COPY map_cells TO '{out}' (FORMAT parquet)")
    return pathlib.Path(out)


def datafusion_cells(dataset, out, script=MAP_SQL):
    """DataFusion: the two tables registered with their partition column, the script, and
    `map_cells` written by DataFusion's own Parquet writer (zstd, its default) as the one
    file `out` (COPY … TO a path with an extension writes a single file)."""
    import pyarrow as pa
    from datafusion import SessionContext

    ctx = SessionContext()
    for table in ("placed", "runs"):
        ctx.register_parquet(table, str(pathlib.Path(dataset) / table),
                             table_partition_cols=[("recording", pa.string())])
    for statement in statements(script):
        ctx.sql(statement).collect()
    ctx.sql(f"COPY map_cells TO '{out}' STORED AS PARQUET").collect()
    return pathlib.Path(out)


def spark_cells(dataset, out, script=MAP_SQL):
    """Spark SQL (local, two cores): the two tables over the dataset's folders with their
    partitions found, the script, and `map_cells` written as one Parquet file (snappy) into
    the folder `out`, which is returned."""
    from pyspark.sql import SparkSession

    out = pathlib.Path(out)
    spark = (SparkSession.builder.master("local[2]").appName("msas map.sql")
             .config("spark.sql.warehouse.dir", str(out.parent / (out.name + "-warehouse")))
             .config("spark.ui.enabled", "false")
             .config("spark.driver.host", "127.0.0.1")
             .getOrCreate())
    spark.sparkContext.setLogLevel("ERROR")
    prelude = f"""
CREATE TABLE placed USING parquet LOCATION '{pathlib.Path(dataset) / "placed"}';
MSCK REPAIR TABLE placed;
CREATE TABLE runs USING parquet LOCATION '{pathlib.Path(dataset) / "runs"}';
MSCK REPAIR TABLE runs;
"""
    epilogue = f"""
INSERT OVERWRITE DIRECTORY '{out}' USING parquet SELECT /*+ COALESCE(1) */ * FROM map_cells;
"""
    try:
        for statement in statements(prelude) + statements(script) + statements(epilogue):
            spark.sql(statement)
    finally:
        spark.stop()
    files = sorted(out.glob("*.parquet"))
    if len(files) != 1:
        raise RuntimeError(f"Spark wrote {len(files)} files into {out}")
    return files[0]


if __name__ == "__main__":
    engine, dataset, out = sys.argv[1:4]
    started = time.monotonic()
    {"duckdb": duckdb_cells, "datafusion": datafusion_cells, "spark": spark_cells}[engine](dataset, out)
    print(f"{engine} {time.monotonic() - started:.1f} s")
