# A sharded `wmra sweep` on Kubernetes: the sweep file (a ConfigMap), a shared volume (a
# ReadWriteMany PersistentVolumeClaim), an Indexed Job whose pod K runs shard K of N into
# $OUT/shards/K, and a merge Job that waits for the N shard manifests and writes the sweep's
# results.csv, summary.json and summary.png into $OUT/merged.
#
#   kubectl apply -f deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete job/wmra-sweep-merge --timeout=24h
#
# N is `completions` of the Indexed Job and SHARDS of both Jobs: change them together.
# `parallelism` is how many shards run at once. Pod K gets K as JOB_COMPLETION_INDEX; a
# failed pod is retried for its index only (backoffLimitPerIndex), and a shard counts as
# done once its folder holds shard.json (written last). OUT names this sweep's folder on the
# volume: use a new one for each sweep (the merge refuses shards of another sweep, but a
# finished shard of the same sweep is taken as it is). The image is any image with the wmra
# binary on PATH and a POSIX shell (e.g. debian:bookworm-slim plus the release binary).
apiVersion: v1
kind: ConfigMap
metadata:
  name: wmra-sweep-file
  labels:
    app.kubernetes.io/name: wmra-sweep
data:
  sweep.toml: |
    # 2 goals x 4 natural frequencies = 8 runs of a 1 s motion.
    [base]
    duration = 1.0

    [grid]
    goal = [[0.20, 0.30, 0.25], [0.15, 0.25, 0.20]]
    natural_frequency = [20.0, 30.0, 40.0, 50.0]
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: wmra-sweep-data
  labels:
    app.kubernetes.io/name: wmra-sweep
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: wmra-sweep
  labels:
    app.kubernetes.io/name: wmra-sweep
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  ttlSecondsAfterFinished: 86400
  template:
    metadata:
      labels:
        app.kubernetes.io/name: wmra-sweep
        app.kubernetes.io/component: shard
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: wmra:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              mkdir -p "$OUT/shards"
              exec "${WMRA:-wmra}" sweep "$SWEEP_FILE" --shard "$JOB_COMPLETION_INDEX/$SHARDS" \
                --jobs "$JOBS" --out "$OUT/shards/$JOB_COMPLETION_INDEX"
          env:
            - name: SHARDS
              value: "4"
            - name: SWEEP_FILE
              value: /config/sweep.toml
            - name: OUT
              value: /data/sweep-1
            # Threads: the container's CPU limit (rounded up to whole cores).
            - name: JOBS
              valueFrom:
                resourceFieldRef:
                  containerName: shard
                  resource: limits.cpu
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: config
              mountPath: /config
              readOnly: true
            - name: data
              mountPath: /data
      volumes:
        - name: config
          configMap:
            name: wmra-sweep-file
        - name: data
          persistentVolumeClaim:
            claimName: wmra-sweep-data
---
apiVersion: batch/v1
kind: Job
metadata:
  name: wmra-sweep-merge
  labels:
    app.kubernetes.io/name: wmra-sweep
spec:
  completions: 1
  backoffLimit: 2
  # The wait for the shards and the merge together.
  activeDeadlineSeconds: 86400
  ttlSecondsAfterFinished: 86400
  template:
    metadata:
      labels:
        app.kubernetes.io/name: wmra-sweep
        app.kubernetes.io/component: merge
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: wmra:0.1.0
          imagePullPolicy: IfNotPresent
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              # Wait until every shard 0..SHARDS-1 has its manifest, then merge them all.
              while :; do
                set --
                done_=0
                k=0
                while [ "$k" -lt "$SHARDS" ]; do
                  set -- "$@" "$OUT/shards/$k"
                  if [ -f "$OUT/shards/$k/shard.json" ]; then done_=$((done_ + 1)); fi
                  k=$((k + 1))
                done
                [ "$done_" -eq "$SHARDS" ] && break
                echo "waiting for shards: $done_ of $SHARDS done"
                sleep "${POLL_SECONDS:-15}"
              done
              exec "${WMRA:-wmra}" sweep merge "$@" --out "$OUT/merged"
          env:
            - name: SHARDS
              value: "4"
            - name: OUT
              value: /data/sweep-1
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "1"
              memory: 4Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: wmra-sweep-data
