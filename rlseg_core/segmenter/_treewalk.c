/* Compiled walk of a tree ensemble on its complete layout (see trees.py, TreeEnsemble._complete).
 *
 * Every tree is a complete binary tree of `depth` levels in heap order: the children of
 * position p are 2p + 1 (left) and 2p + 2 (right); inner positions carry a split feature,
 * threshold and missing-value side, the 2**depth leaf positions a value. A row goes left when
 * x[feature] <= threshold, or when x[feature] is NaN and the missing side is left.
 *
 * The function is called through ctypes with contiguous arrays of the dtypes below. It checks
 * every feature index against n_cols before the walk and returns 1, touching nothing, when one
 * lies outside (0 on success), so a wrong file can never make it read past a row. The rows come feature-major (`X[c * n_rows + r]`
 * is feature c of row r), so the rows' values of the few features one tree splits on lie
 * together in memory. Rows are walked BLOCK at a time, so the independent walks overlap in the
 * processor instead of waiting on each other's loads.
 * The module is also importable (it defines no Python functions), so tools that import every
 * extension module of a package find a valid one.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

#define BLOCK 8

static inline int64_t step(const double *x, int64_t n_rows, const int64_t *f, const double *th,
                           const uint8_t *ml, int64_t node)
{
    const double v = x[f[node] * n_rows];
    return 2 * node + 2 - ((v <= th[node]) | (isnan(v) & ml[node]));
}

int rlseg_walk_complete(const double *X, int64_t n_rows, int64_t n_cols,
                        const int64_t *feature, const double *threshold,
                        const uint8_t *missing_left, const double *leaf_value,
                        int64_t n_trees, int64_t depth, double bias, double *out)
{
    if (depth < 0 || depth > 62)
        return 1;
    const int64_t inner = ((int64_t)1 << depth) - 1;
    for (int64_t i = 0; i < n_trees * inner; i++)
        if (feature[i] < 0 || feature[i] >= n_cols)
            return 1;
    for (int64_t r = 0; r < n_rows; r++)
        out[r] = bias;
    for (int64_t t = 0; t < n_trees; t++) {
        const int64_t *f = feature + t * inner;
        const double *th = threshold + t * inner;
        const uint8_t *ml = missing_left + t * inner;
        const double *lv = leaf_value + t * (inner + 1) - inner;
        int64_t r0 = 0;
        for (; r0 + BLOCK <= n_rows; r0 += BLOCK) {
            int64_t node[BLOCK] = {0};
            for (int64_t d = 0; d < depth; d++)
                for (int j = 0; j < BLOCK; j++)
                    node[j] = step(X + r0 + j, n_rows, f, th, ml, node[j]);
            for (int j = 0; j < BLOCK; j++)
                out[r0 + j] += lv[node[j]];
        }
        for (int64_t r = r0; r < n_rows; r++) {
            int64_t node = 0;
            for (int64_t d = 0; d < depth; d++)
                node = step(X + r, n_rows, f, th, ml, node);
            out[r] += lv[node];
        }
    }
    return 0;
}

static struct PyModuleDef treewalk_module = {
    PyModuleDef_HEAD_INIT, "_treewalk",
    "Compiled tree-ensemble walk, called through ctypes by rlseg_core.segmenter.trees.", -1, NULL,
};

PyMODINIT_FUNC PyInit__treewalk(void) { return PyModule_Create(&treewalk_module); }
