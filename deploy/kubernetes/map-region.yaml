# One pass of canopus map over a region as a Kubernetes Indexed Job: one pod per tile, the
# tile being the pod's completion index (canopus reads JOB_COMPLETION_INDEX through
# `--index env`). deploy/kubernetes/map_region.sh fills in the @...@ fields and runs the three
# passes (grey, sums, crowns) one after another, then the merge job below.
#
# The image must hold the canopus binary on its PATH (`cargo build --release`, copied into any
# glibc-based image), and the volume `canopus-data` (a ReadWriteMany PersistentVolumeClaim)
# the tiles, the manifest and the output folder, at the same paths for every pod.
apiVersion: batch/v1
kind: Job
metadata:
  name: canopus-@PASS@
  labels:
    app: canopus
    canopus/pass: "@PASS@"
spec:
  completionMode: Indexed
  completions: @TILES@
  parallelism: @PARALLELISM@
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  template:
    metadata:
      labels:
        app: canopus
    spec:
      restartPolicy: Never
      containers:
        - name: canopus
          image: @IMAGE@
          command: ["canopus", "map", "--manifest", "@MANIFEST@", "--index", "env", "--pass", "@PASS@", "-o", "@OUT@"]
          env:
            - name: RAYON_NUM_THREADS
              value: "2"
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: canopus-data}
---
# The merge: the parts joined into the region's map and its global index.
apiVersion: batch/v1
kind: Job
metadata:
  name: canopus-merge
  labels:
    app: canopus
    canopus/pass: merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: canopus
          image: @IMAGE@
          command: ["canopus", "merge", "@OUT@", "-o", "@REGION@", "--manifest", "@MANIFEST@"]
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: canopus-data}
