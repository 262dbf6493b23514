// A fixed-size ring of the live samples the charts draw (uPlot's streaming idiom): every value
// is written twice, at slot i and i + capacity, so the newest `length` values are always one
// contiguous range and a chart gets views of it, never a copy or a new array per frame.

export class SampleRing {
  readonly capacity: number;
  readonly series: number;
  private readonly cols: Float64Array[];
  private count = 0;

  /** `series` columns (the first is time); at most `capacity` rows are kept. */
  constructor(capacity: number, series: number) {
    if (!(capacity >= 1) || !(series >= 1)) throw new RangeError("capacity and series ≥ 1");
    this.capacity = Math.floor(capacity);
    this.series = series;
    this.cols = Array.from({ length: series }, () => new Float64Array(2 * this.capacity));
  }

  /** Rows kept now (at most `capacity`). */
  get length(): number {
    return Math.min(this.count, this.capacity);
  }

  /** Rows pushed since the start (or the last clear). */
  get total(): number {
    return this.count;
  }

  /** Append one row; a missing value (null, undefined) is stored as NaN. */
  push(row: readonly (number | null | undefined)[]): void {
    const slot = this.count % this.capacity;
    for (let c = 0; c < this.series; c++) {
      const v = row[c];
      const x = v === null || v === undefined ? NaN : v;
      const col = this.cols[c];
      col[slot] = x;
      col[slot + this.capacity] = x;
    }
    this.count++;
  }

  /** The newest rows, oldest first, as views (valid until the next push). */
  view(): Float64Array[] {
    const len = this.length;
    const start = (this.count - len) % this.capacity;
    return this.cols.map((col) => col.subarray(start, start + len));
  }

  /** The newest value of column `c`, NaN if empty. */
  last(c: number): number {
    if (this.count === 0) return NaN;
    return this.cols[c][(this.count - 1) % this.capacity];
  }

  clear(): void {
    this.count = 0;
  }
}
